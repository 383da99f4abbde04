"""Rendering a stored sequence: replay hand qpos and object q in the MuJoCo scene, caption below.

The replay is kinematic (``mj_forward`` per frame, no physics), so the video shows exactly what was
recorded. Offscreen rendering uses ``MUJOCO_GL=egl`` when no display is set. The file type follows
the extension: ``.mp4`` (imageio-ffmpeg) or ``.gif`` (Pillow).
"""

from __future__ import annotations

import math
import os
import textwrap

import numpy as np

from haoi_envs.data.schema import SequenceRecord
from haoi_envs.errors import check_choice
from haoi_envs.video import VIDEO_EXTENSIONS, write_video

__all__ = ["VIDEO_EXTENSIONS", "draw_caption", "render_sequence", "replay_frames", "write_video"]

CAMERA_AZIMUTH = 205.0
"""Camera azimuth, degrees: in front of the object (its front faces +x), a little to the side."""
CAMERA_ELEVATION = -30.0
CAPTION_FONT_FRACTION = 0.035
"""Caption font size as a fraction of the image width."""
CAPTION_PLACES = ("below", "above", "over")
"""Where :func:`draw_caption` puts the text: a band added below or above the frames, or over
their bottom (the frames keep their size, the text hides what is there)."""
MIN_SCENE_FRACTION = 0.5
"""The least share of a captioned frame's height (at most 3/4 of its width) that
:func:`replay_frames` keeps for the scene."""


def replay_frames(record: SequenceRecord, width: int = 480, height: int | None = None,
                  caption: bool = True, show_collision: bool = False) -> np.ndarray:  # fmt: skip
    """Renders every frame of a sequence.

    Args:
        record: the sequence.
        width: image width, pixels.
        height: image height, pixels (default: 3/4 of the width), the caption band included.
        caption: put the caption (and the instruction) in a band below the scene, which is
            rendered in the height the band leaves (at least :data:`MIN_SCENE_FRACTION` of it),
            so the text hides nothing.
        show_collision: draw the hand's collision capsules under a translucent skin (debugging;
            by default the hand is its 778-vertex skin).

    Returns:
        (T, H, W, 3) uint8 images; ``H`` is ``height`` (more only where a narrow image's caption
        needs more than half of it).
    """
    import mujoco

    from haoi_envs.envs.manipulation_scene import ManipulationScene
    from haoi_envs.envs.mano_embodiment import ManoEmbodiment
    from haoi_envs.objects import make_object
    from haoi_envs.render import SceneRenderer, look_at_camera

    default = round(width * 0.75)
    height = height or default
    scene_height = height
    if caption:
        band = caption_band_height(width, record.caption, record.instruction)
        least = math.ceil(MIN_SCENE_FRACTION * min(height, default))
        scene_height = max(height - band, least)
    obj = make_object(record.category, record.instance, variant=record.variant or None)
    hand = ManoEmbodiment(shape=np.asarray(record.hand_shape), show_collision=show_collision)
    scene = ManipulationScene(obj, hand)
    m = scene.model
    d = mujoco.MjData(m)
    lo, hi = obj.bounds(record.object_q[0].astype(np.float64))
    kp = record.keypoints.reshape(-1, 3)
    bounds = np.stack([np.minimum(lo, kp.min(0)), np.maximum(hi, kp.max(0))])
    cam = look_at_camera(bounds, azimuth=CAMERA_AZIMUTH, elevation=CAMERA_ELEVATION, zoom=1.3)
    renderer = SceneRenderer(m, width, scene_height)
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
        out = draw_caption(out, record.caption, record.instruction, where="below")
    return out


def _caption_layout(width: int, text: str, subtitle: str, font_fraction: float | None = None):
    """``(font, font size px, [(line, rgb)])`` of a caption wrapped to an image ``width`` px."""
    from PIL import ImageFont

    size = max(10, int(width * (font_fraction or CAPTION_FONT_FRACTION)))
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    chars = max(20, int(width / (0.55 * size)))
    lines = [(ln, (255, 255, 255)) for ln in textwrap.wrap(text, chars)]
    if subtitle:
        lines += [(ln, (190, 190, 190)) for ln in textwrap.wrap(subtitle, chars)]
    return font, size, lines


def caption_lines(width: int, text: str, subtitle: str = "",
                  font_fraction: float | None = None) -> int:  # fmt: skip
    """How many lines a caption (and subtitle) wraps to on an image ``width`` pixels wide."""
    return len(_caption_layout(width, text, subtitle, font_fraction)[2])


def caption_band_height(width: int, text: str, subtitle: str = "", lines: int | None = None,
                        font_fraction: float | None = None) -> int:  # fmt: skip
    """Height (pixels, a multiple of 2) of the band that holds a caption on an image ``width``
    pixels wide; ``lines``: room for that many lines instead of the caption's own count;
    ``font_fraction``: font size over width (default :data:`CAPTION_FONT_FRACTION`)."""
    _, size, wrapped = _caption_layout(width, text, subtitle, font_fraction)
    n = max(len(wrapped), lines or 0)
    band = int((n * 1.25 + 0.6) * size)
    return band + band % 2  # even, as video encoders want


def draw_caption(frames: np.ndarray, text: str, subtitle: str = "", where: str = "below",
                 lines: int | None = None, font_fraction: float | None = None,
                 ) -> np.ndarray:  # fmt: skip
    """Writes wrapped text in a dark band below (or above, or over the bottom of) each frame.

    Args:
        frames: (T, H, W, 3) uint8 images.
        text: the caption.
        subtitle: a second paragraph (e.g. the instruction), drawn in grey.
        where: ``"below"`` or ``"above"`` (a band of :func:`caption_band_height` pixels added to
            the frames, so the text hides nothing) or ``"over"`` (on the bottom of the frames).
        lines: make the band hold this many lines (frames captioned side by side then have one
            height); default: the text's own count.
        font_fraction: font size as a fraction of the width (default
            :data:`CAPTION_FONT_FRACTION`).

    Returns:
        (T, H + band, W, 3) uint8 images with the text (``"over"``: (T, H, W, 3)).

    Raises:
        InvalidChoiceError: ``where`` is not one of :data:`CAPTION_PLACES`.
    """
    from PIL import Image, ImageDraw

    check_choice("caption place", where, CAPTION_PLACES)
    T, H, W, _ = frames.shape
    font, size, wrapped = _caption_layout(W, text, subtitle, font_fraction)
    band = caption_band_height(W, text, subtitle, lines, font_fraction)
    total = H if where == "over" else H + band
    top = {"below": H, "above": 0, "over": H - band}[where]
    overlay = Image.new("RGBA", (W, total), (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    draw.rectangle([0, top, W - 1, top + band - 1], fill=(0, 0, 0, 170 if where == "over" else 255))
    y = top + int(0.3 * size)
    for ln, colour in wrapped:
        draw.text((int(0.4 * size), y), ln, fill=(*colour, 255), font=font)
        y += int(1.25 * size)
    y0 = band if where == "above" else 0
    out = np.empty((T, total, W, 3), np.uint8)
    canvas = Image.new("RGBA", (W, total), (0, 0, 0, 255))
    for t in range(T):
        canvas.paste(Image.fromarray(frames[t]).convert("RGBA"), (0, y0))
        out[t] = np.asarray(Image.alpha_composite(canvas, overlay).convert("RGB"))
    return out


def render_sequence(record: SequenceRecord, path: str | os.PathLike, width: int = 480,
                    fps: int = 25, scene_height: int | None = None) -> str:  # fmt: skip
    """Renders a sequence to a video file, the scene ``width`` x ``scene_height`` pixels
    (default 3/4 ``width``) with its caption and instruction in a band below it (the height
    rounded up to a multiple of 8, as video encoders want); returns the path."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    check_choice("video extension", ext, VIDEO_EXTENSIONS)
    scene = round(width * 0.75) if scene_height is None else int(scene_height)
    height = scene + caption_band_height(width, record.caption, record.instruction)
    height += -height % 8
    return write_video(path, replay_frames(record, width=width, height=height), fps=fps)
