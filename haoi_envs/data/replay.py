"""Rendering a stored sequence: replay hand qpos and object q in the MuJoCo scene, caption on top.

The replay is kinematic (``mj_forward`` per frame, no physics), so the video shows exactly what was
recorded. Offscreen rendering uses ``MUJOCO_GL=egl`` when no display is set. The file type follows
the extension: ``.mp4`` (imageio-ffmpeg) or ``.gif`` (Pillow).
"""

from __future__ import annotations

import os
import textwrap

import numpy as np

from haoi_envs.data.schema import SequenceRecord
from haoi_envs.errors import InvalidArgumentError, check_choice

VIDEO_EXTENSIONS = (".mp4", ".gif")
CAMERA_AZIMUTH = 205.0
"""Camera azimuth, degrees: in front of the object (its front faces +x), a little to the side."""
CAMERA_ELEVATION = -30.0
CAPTION_FONT_FRACTION = 0.035
"""Caption font size as a fraction of the image width."""


def replay_frames(record: SequenceRecord, width: int = 480, height: int | None = None,
                  caption: bool = True) -> np.ndarray:  # fmt: skip
    """Renders every frame of a sequence.

    Args:
        record: the sequence.
        width: image width, pixels.
        height: image height, pixels (default: 3/4 of the width).
        caption: draw the caption (and the instruction) onto the frames.

    Returns:
        (T, H, W, 3) uint8 images.
    """
    import mujoco

    from haoi_envs.envs.manipulation_scene import ManipulationScene
    from haoi_envs.envs.mano_embodiment import ManoEmbodiment
    from haoi_envs.objects import make_object
    from haoi_envs.render import SceneRenderer, look_at_camera

    height = height or round(width * 0.75)
    obj = make_object(record.category, record.instance, variant=record.variant or None)
    scene = ManipulationScene(obj, ManoEmbodiment(shape=np.asarray(record.hand_shape)))
    m = scene.model
    d = mujoco.MjData(m)
    lo, hi = obj.bounds(record.object_q[0].astype(np.float64))
    kp = record.keypoints.reshape(-1, 3)
    bounds = np.stack([np.minimum(lo, kp.min(0)), np.maximum(hi, kp.max(0))])
    cam = look_at_camera(bounds, azimuth=CAMERA_AZIMUTH, elevation=CAMERA_ELEVATION, zoom=1.3)
    renderer = SceneRenderer(m, width, height)
    frames = []
    try:
        for t in range(record.num_frames):
            d.qpos[scene.hand_qpos_adr] = record.hand_qpos[t]
            scene.set_object_q(d, record.object_q[t].astype(np.float64))
            mujoco.mj_forward(m, d)
            frames.append(renderer.render(d, cam))
    finally:
        renderer.close()
    out = np.stack(frames)
    if caption:
        out = draw_caption(out, record.caption, record.instruction)
    return out


def draw_caption(frames: np.ndarray, text: str, subtitle: str = "") -> np.ndarray:
    """Draws wrapped text on a dark band at the bottom of each frame.

    Args:
        frames: (T, H, W, 3) uint8 images.
        text: the caption.
        subtitle: a second paragraph (e.g. the instruction), drawn in grey.

    Returns:
        (T, H, W, 3) uint8 images with the text.
    """
    from PIL import Image, ImageDraw, ImageFont

    T, H, W, _ = frames.shape
    size = max(10, int(W * CAPTION_FONT_FRACTION))
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    chars = max(20, int(W / (0.55 * size)))
    lines = [(ln, (255, 255, 255)) for ln in textwrap.wrap(text, chars)]
    if subtitle:
        lines += [(ln, (190, 190, 190)) for ln in textwrap.wrap(subtitle, chars)]
    band = int((len(lines) * 1.25 + 0.6) * size)
    overlay = Image.new("RGBA", (W, H), (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    draw.rectangle([0, H - band, W, H], fill=(0, 0, 0, 170))
    y = H - band + int(0.3 * size)
    for ln, colour in lines:
        draw.text((int(0.4 * size), y), ln, fill=(*colour, 255), font=font)
        y += int(1.25 * size)
    out = np.empty_like(frames)
    for t in range(T):
        img = Image.fromarray(frames[t]).convert("RGBA")
        out[t] = np.asarray(Image.alpha_composite(img, overlay).convert("RGB"))
    return out


def write_video(path: str | os.PathLike, frames: np.ndarray, fps: int = 25) -> str:
    """Writes frames to ``.mp4`` or ``.gif`` atomically (temporary file, then rename).

    Raises:
        InvalidChoiceError: another extension.
    """
    import imageio.v3 as iio

    from haoi_envs.data.shard import temporary_path

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    check_choice("video extension", ext, VIDEO_EXTENSIONS)
    if fps < 1:
        raise InvalidArgumentError(f"fps must be positive, got {fps}")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = temporary_path(path) + ext
    try:
        if ext == ".mp4":
            iio.imwrite(tmp, frames, fps=fps, extension=".mp4", macro_block_size=8)
        else:
            iio.imwrite(tmp, frames, duration=round(1000 / fps), loop=0, extension=".gif")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def render_sequence(record: SequenceRecord, path: str | os.PathLike, width: int = 480,
                    fps: int = 25) -> str:  # fmt: skip
    """Renders a sequence with its caption to a video file; returns the path."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    check_choice("video extension", ext, VIDEO_EXTENSIONS)
    return write_video(path, replay_frames(record, width=width), fps=fps)
