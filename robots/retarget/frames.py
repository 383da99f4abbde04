"""Input frames of keypoint sequences and their conversion to the z-up world.

Three input frames are understood (``RetargetConfig.input_frame``):

- ``"world"``: the simulation world, z up (metres). Used as is: the wrist goes where it is.
- ``"camera"``: a camera's frame, x right, y down, z forward (the convention of
  ``shared/data/real_hand/README.md``). The camera is taken to look horizontally along the world
  +x axis: ``x_world = z_cam``, ``y_world = -x_cam``, ``z_world = -y_cam``. The sequence is then
  translated so that its mean wrist (over valid frames) lands at ``placement``, in front of the
  robot's workspace origin.
- ``"wrist"``: the MANO-like hand frame (``haoi_envs.constants``: x wrist to middle knuckle, y
  toward the thumb, z dorsal; wrist at the origin). The hand frame is aligned with the world (palm
  down, fingers along +x) and the wrist placed at ``placement``.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.errors import check_choice
from robots.retarget.config import INPUT_FRAMES

CAMERA_TO_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""Rotation taking camera-frame vectors (x right, y down, z forward) to the z-up world."""


def to_world(
    keypoints: np.ndarray, frame: str, placement: tuple[float, float, float]
) -> np.ndarray:
    """Converts keypoints to the world frame.

    Args:
        keypoints: (T, 21, 3) keypoints in ``frame``, metres; non-finite entries (missing
            keypoints) stay non-finite.
        frame: one of :data:`INPUT_FRAMES`.
        placement: (3,) world position of the mean wrist (``"camera"``) or of the wrist
            (``"wrist"``), metres.

    Returns:
        (T, 21, 3) world-frame keypoints, metres.
    """
    check_choice("input frame", frame, INPUT_FRAMES)
    kp = np.asarray(keypoints, dtype=np.float64)
    p = np.asarray(placement, dtype=np.float64)
    if frame == "world":
        return kp.copy()
    if frame == "wrist":
        return kp + p
    world = kp @ CAMERA_TO_WORLD.T
    wrists = world[:, 0]
    valid = np.isfinite(wrists).all(axis=-1)
    centre = wrists[valid].mean(axis=0) if valid.any() else np.zeros(3)
    return world + (p - centre)
