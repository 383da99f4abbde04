"""The 20 bones between MANO-21 keypoints and their lengths."""

from __future__ import annotations

import numpy as np
import torch

from haoi_envs.constants import NUM_KEYPOINTS
from haoi_envs.errors import InvalidArgumentError

KEYPOINT_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0,
                                     17, 18, 19)  # fmt: skip
"""Parent of each MANO-21 keypoint (-1 for the wrist): each digit is a chain from the wrist."""

BONES: tuple[tuple[int, int], ...] = tuple(
    (KEYPOINT_PARENTS[i], i) for i in range(1, NUM_KEYPOINTS)
)
"""The 20 bones ``(parent, child)``, bone ``i`` ending at keypoint ``i + 1``: for each digit
(thumb, index, middle, ring, little) wrist->base, base->middle, middle->distal, distal->tip."""


def bone_lengths(keypoints: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Lengths of the 20 :data:`BONES`.

    Args:
        keypoints: (..., 21, 3) keypoints in MANO-21 order (tensor or array), any length unit.

    Returns:
        (..., 20) bone lengths in the same unit, same type as the input.

    Raises:
        InvalidArgumentError: ``keypoints`` is not (..., 21, 3).
    """
    shape = tuple(keypoints.shape) if hasattr(keypoints, "shape") else np.shape(keypoints)
    if len(shape) < 2 or shape[-2:] != (NUM_KEYPOINTS, 3):
        raise InvalidArgumentError(f"keypoints: expected shape (..., 21, 3), got {shape}")
    parents = [p for p, _ in BONES]
    children = [c for _, c in BONES]
    if isinstance(keypoints, torch.Tensor):
        d = keypoints[..., children, :] - keypoints[..., parents, :]
        return torch.linalg.vector_norm(d, dim=-1)
    k = np.asarray(keypoints, dtype=np.float64)
    return np.linalg.norm(k[..., children, :] - k[..., parents, :], axis=-1)
