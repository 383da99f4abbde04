"""Human-to-robot scale calibration from bone lengths."""

from __future__ import annotations

import numpy as np

from robots.retarget.errors import RetargetInputError

KEYPOINT_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19,
)  # fmt: skip
"""Parent of each MANO-21 keypoint (-1 for the wrist): each finger is a chain from the wrist."""


def bone_lengths(keypoints: np.ndarray) -> np.ndarray:
    """Lengths of the 20 bones (keypoint to parent), MANO-21 order of the child.

    Args:
        keypoints: (..., 21, 3) keypoints, metres.

    Returns:
        (..., 20) lengths, metres.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    parents = np.asarray(KEYPOINT_PARENTS[1:])
    return np.linalg.norm(kp[..., 1:, :] - kp[..., parents, :], axis=-1)


def calibrate_scale(human_keypoints: np.ndarray, robot_keypoints: np.ndarray) -> float:
    """Least-squares ratio of the robot's bone lengths to the human's.

    The human bone lengths are the per-bone medians over the frames (robust to noisy frames);
    the scale ``s`` minimises ``sum_b (L_robot,b - s L_human,b)^2`` over the 20 bones.

    Args:
        human_keypoints: (T, 21, 3) or (21, 3) keypoints of valid frames, metres.
        robot_keypoints: (21, 3) robot keypoints at rest, metres.

    Returns:
        The scale (robot length per human length).

    Raises:
        RetargetInputError: if the human keypoints give no usable bone length.
    """
    lengths = bone_lengths(np.asarray(human_keypoints, dtype=np.float64).reshape(-1, 21, 3))
    lengths = np.where(np.isfinite(lengths), lengths, np.nan)
    finite_bones = np.isfinite(lengths).any(axis=0)
    human = np.full(20, np.nan)
    if finite_bones.any():
        human[finite_bones] = np.nanmedian(lengths[:, finite_bones], axis=0)
    robot = bone_lengths(robot_keypoints)
    ok = np.isfinite(human) & (human > 1e-6)
    if not ok.any():
        raise RetargetInputError(
            "cannot calibrate the human-to-robot scale: no finite, non-zero bone length in the "
            "keypoints; give RetargetConfig(scale=...) or valid keypoints"
        )
    return float(robot[ok] @ human[ok] / (human[ok] @ human[ok]))
