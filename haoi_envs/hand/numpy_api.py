"""Numpy convenience API of the MANO-like hand (float64, CPU)."""

from __future__ import annotations

import functools

import numpy as np
import torch

from haoi_envs.hand.model import ManoLikeHand


@functools.lru_cache(maxsize=1)
def _model() -> ManoLikeHand:
    return ManoLikeHand(dtype=torch.float64)


def forward_numpy(
    rot: np.ndarray,
    pose: np.ndarray,
    trans: np.ndarray,
    shape: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Poses the hand with numpy inputs (float64, CPU); same arguments as ``ManoLikeHand``.

    Args:
        rot: (..., 3) axis-angle (or (..., 6) 6D) global rotation about the wrist.
        pose: (..., 45) axis-angle or (..., 90) 6D pose of MANO joints 1..15.
        trans: (..., 3) wrist position, metres.
        shape: (10,) or (..., 10) shape parameters; ``None`` for the adult mean.

    Returns:
        ``{"vertices": (..., 778, 3), "keypoints": (..., 21, 3), "joints": (..., 16, 3),
        "transforms": (..., 16, 4, 4)}``, float64, metres.

    Raises:
        InvalidArgumentError: an argument has the wrong shape.
    """
    with torch.no_grad():
        out = _model()(rot, pose, trans, shape)
    return {
        "vertices": out.vertices.numpy(),
        "keypoints": out.keypoints.numpy(),
        "joints": out.joints.numpy(),
        "transforms": out.transforms.numpy(),
    }


def rest_keypoints(shape: np.ndarray | None = None) -> np.ndarray:
    """The 21 keypoints of the flat rest hand in the hand frame.

    Args:
        shape: (10,) shape parameters; ``None`` for the adult mean.

    Returns:
        (21, 3) keypoints in MANO-21 order, metres (float64).

    Raises:
        InvalidArgumentError: ``shape`` is not (10,).
    """
    with torch.no_grad():
        z = torch.zeros
        sh = None if shape is None else torch.as_tensor(np.asarray(shape, dtype=np.float64))
        kp = _model().keypoints(z(3, dtype=torch.float64), z(45, dtype=torch.float64),
                                z(3, dtype=torch.float64), sh)  # fmt: skip
    return kp.numpy()
