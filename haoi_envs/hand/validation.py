"""Checks and normalises the hand's (rot, pose, trans, shape) arguments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.hand.anatomy import NUM_SHAPE

POSE_SIZES: tuple[int, ...] = (45, 90)
"""Accepted last-dim sizes of ``pose``: 15 x axis-angle or 15 x 6D."""
ROT_SIZES: tuple[int, ...] = (3, 6)
"""Accepted last-dim sizes of ``rot``: axis-angle or 6D."""


@dataclass(frozen=True)
class HandArgs:
    """Flattened, validated hand arguments.

    Attributes:
        rot: (N, 3) or (N, 6) global rotation.
        pose: (N, 45) or (N, 90) pose of MANO joints 1..15.
        trans: (N, 3) wrist position, metres.
        shape: (N, 10), (1, 10) or ``None`` (mean shape).
        lead: the original leading dims; ``N = prod(lead)``.
    """

    rot: torch.Tensor
    pose: torch.Tensor
    trans: torch.Tensor
    shape: torch.Tensor | None
    lead: tuple[int, ...]


def _tensor(x: object, what: str, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(dtype=dtype, device=device)
    try:
        return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype, device=device)
    except (TypeError, ValueError) as e:
        raise InvalidArgumentError(f"{what}: expected a float array, got {type(x).__name__}") from e


def _shape_str(lead: tuple[int, ...], last: str) -> str:
    return "(" + ", ".join([*(str(d) for d in lead), last]) + ")"


def check_hand_args(
    rot: object,
    pose: object,
    trans: object,
    shape: object | None,
    dtype: torch.dtype,
    device: torch.device,
) -> HandArgs:
    """Validates the hand's arguments against each other and flattens their leading dims.

    The leading dims ``(...)`` are taken from ``pose``; ``rot`` and ``trans`` must have the same,
    ``shape`` either the same or none (a single (10,) shape for every hand).

    Args:
        rot: (..., 3) axis-angle or (..., 6) 6D global rotation about the wrist.
        pose: (..., 45) axis-angle or (..., 90) 6D pose of MANO joints 1..15.
        trans: (..., 3) wrist position, metres.
        shape: (10,) or (..., 10) shape parameters, or ``None``.
        dtype: dtype to convert to.
        device: device to move to.

    Returns:
        The :class:`HandArgs`.

    Raises:
        InvalidArgumentError: naming the argument, the expected and the given shape.
    """
    pose_t = _tensor(pose, "pose", dtype, device)
    if pose_t.ndim < 1 or pose_t.shape[-1] not in POSE_SIZES:
        raise InvalidArgumentError(
            f"pose: expected shape (..., 45) axis-angle or (..., 90) 6D, got {tuple(pose_t.shape)}"
        )
    lead = tuple(pose_t.shape[:-1])
    rot_t = _tensor(rot, "rot", dtype, device)
    if tuple(rot_t.shape[:-1]) != lead or rot_t.shape[-1] not in ROT_SIZES:
        raise InvalidArgumentError(
            f"rot: expected shape {_shape_str(lead, '3')} axis-angle or {_shape_str(lead, '6')} "
            f"6D (the leading dims of pose), got {tuple(rot_t.shape)}"
        )
    trans_t = _tensor(trans, "trans", dtype, device)
    if tuple(trans_t.shape) != (*lead, 3):
        raise InvalidArgumentError(
            f"trans: expected shape {_shape_str(lead, '3')} (the leading dims of pose), "
            f"got {tuple(trans_t.shape)}"
        )
    n = int(np.prod(lead)) if lead else 1
    shape_t = None
    if shape is not None:
        shape_t = _tensor(shape, "shape", dtype, device)
        if tuple(shape_t.shape) == (NUM_SHAPE,):
            shape_t = shape_t[None]
        elif tuple(shape_t.shape) == (*lead, NUM_SHAPE):
            shape_t = shape_t.reshape(n, NUM_SHAPE)
        else:
            raise InvalidArgumentError(
                f"shape: expected shape ({NUM_SHAPE},) or {_shape_str(lead, str(NUM_SHAPE))}, "
                f"got {tuple(shape_t.shape)}"
            )
    return HandArgs(
        rot=rot_t.reshape(n, rot_t.shape[-1]),
        pose=pose_t.reshape(n, pose_t.shape[-1]),
        trans=trans_t.reshape(n, 3),
        shape=shape_t,
        lead=lead,
    )
