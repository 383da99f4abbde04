"""The sequence rule: which source frames the model speaks (keyframes), and back to full rate.

A sequence of T frames is spoken as ``K = ceil((T - 1) / stride) + 1`` keyframes evenly spaced
over [0, T - 1] (rounded to frames), first and last frame included; if K exceeds ``max_frames``
the stride grows until it fits, so long sequences are thinned, never cut. Decoded keyframes are
interpolated back to ``(K - 1) * stride + 1`` frames: translations and joint values linearly, the
wrist rotation and each finger joint's rotation along the shortest arc (slerp).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from policies.lm.errors import LMInputError


def keyframe_count(num_frames: int, stride: int, max_frames: int) -> int:
    """K, the keyframes of a sequence of ``num_frames`` frames (see the module docstring).

    Raises:
        LMInputError: fewer than 2 frames, or a stride or bound below 1.
    """
    if num_frames < 2:
        raise LMInputError("num_frames", f"a sequence needs at least 2 frames, got {num_frames}")
    if stride < 1 or max_frames < 2:
        raise LMInputError(
            "frame_stride", f"stride {stride} and max_frames {max_frames} must be >= 1 and >= 2"
        )
    k = math.ceil((num_frames - 1) / stride) + 1
    return min(k, max_frames, num_frames)


def keyframe_indices(num_frames: int, stride: int, max_frames: int) -> np.ndarray:
    """(K,) int64 source frame of each keyframe, first 0 and last ``num_frames - 1``."""
    k = keyframe_count(num_frames, stride, max_frames)
    return np.round(np.linspace(0, num_frames - 1, k)).astype(np.int64)


def upsample(
    rot: np.ndarray,
    pose: np.ndarray,
    trans: np.ndarray,
    extra: dict[str, np.ndarray],
    stride: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Interpolates K keyframes to ``(K - 1) * stride + 1`` frames.

    Args:
        rot: (K, 3) wrist rotation, axis-angle, rad.
        pose: (K, 45) finger pose, axis-angle per joint, rad.
        trans: (K, 3) wrist translation, m.
        extra: more (K, ...) arrays interpolated linearly (joint values, J, keypoints).
        stride: frames per keyframe interval.

    Returns:
        ``rot, pose, trans, extra`` at the full rate.
    """
    k = rot.shape[0]
    if k < 2 or stride == 1:
        return rot, pose, trans, dict(extra)
    t_key = np.arange(k, dtype=np.float64) * stride
    t = np.arange((k - 1) * stride + 1, dtype=np.float64)

    def slerp(aa: np.ndarray) -> np.ndarray:  # (K, 3) -> (len(t), 3)
        return Slerp(t_key, Rotation.from_rotvec(aa))(t).as_rotvec()

    rot_f = slerp(np.asarray(rot, dtype=np.float64))
    p = np.asarray(pose, dtype=np.float64).reshape(k, 15, 3)
    pose_f = np.stack([slerp(p[:, j]) for j in range(15)], 1).reshape(len(t), 45)

    def lin(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        flat = a.reshape(k, -1)
        out = np.stack([np.interp(t, t_key, flat[:, c]) for c in range(flat.shape[1])], 1)
        return out.reshape(len(t), *a.shape[1:])

    return (
        rot_f.astype(np.float32),
        pose_f.astype(np.float32),
        lin(trans).astype(np.float32),
        {key: lin(v).astype(np.float32) for key, v in extra.items()},
    )
