"""Writing videos: MP4 (H.264 through imageio-ffmpeg) or GIF, atomically."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from haoi_envs.atomic import atomic_write
from haoi_envs.errors import InvalidArgumentError, check_choice

VIDEO_EXTENSIONS = (".mp4", ".gif")
"""The video formats haoi writes (chosen by the file's extension)."""


def write_video(
    path: str | os.PathLike, frames: np.ndarray | Sequence[np.ndarray], fps: float = 25.0
) -> str:
    """Writes frames to ``.mp4`` or ``.gif`` atomically (temporary file, then rename).

    Args:
        path: the video file; its extension picks the format.
        frames: (T, H, W, 3) uint8 images (an array or a sequence of (H, W, 3) images).
        fps: frames per second (any positive number).

    Returns:
        ``path``.

    Raises:
        InvalidChoiceError: another extension.
        InvalidArgumentError: no frames, or ``fps`` not positive.
        OutputPathError: the folder cannot be created (a file is in the way ...).
    """
    import imageio.v3 as iio

    from haoi_envs.cli.outputs import make_dirs

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    check_choice("video extension", ext, VIDEO_EXTENSIONS)
    if len(frames) == 0:
        raise InvalidArgumentError(f"no frames to write to {path!r}")
    if not fps > 0:
        raise InvalidArgumentError(f"fps must be positive, got {fps}")
    video = np.asarray(np.stack(list(frames)) if not isinstance(frames, np.ndarray) else frames)
    make_dirs(os.path.dirname(os.path.abspath(path)), "folder of the video")

    def write(tmp: str) -> None:
        if ext == ".mp4":
            iio.imwrite(tmp, video, fps=fps, extension=".mp4", macro_block_size=8)
        else:
            iio.imwrite(tmp, video, duration=1000.0 / fps, loop=0, extension=".gif")

    return atomic_write(path, write, suffix=ext, fsync=False)
