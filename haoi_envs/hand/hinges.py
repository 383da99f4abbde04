"""The hand's 21 anatomical hinge degrees of freedom and their exact link to MANO pose vectors.

Each hinge turns about one axis of its digit's rest frame (:data:`~haoi_envs.hand.anatomy.
DIGIT_FRAMES`: local x along the digit, y the flexion axis, z out of the nail). A joint's rotation
in its local frame is the product of its hinges' rotations in :data:`HINGE_NAMES` order:

* finger MCP (index, middle, ring, little): ``Rz(abd) @ Ry(flex)`` (abduction first, so a fully
  flexed finger cannot swing sideways);
* finger PIP and DIP, thumb MCP and IP: ``Ry(flex)``;
* thumb CMC: ``Rz(abd) @ Ry(flex) @ Rx(rot)``.

MANO's pose for joint ``k`` is that rotation expressed in the rest-aligned (hand) frame,
``F_k @ R_local @ F_k^T``, as axis-angle. Signs: flexion is positive toward the palm (the pulp
side); finger abduction is positive toward the thumb (+y); thumb CMC ``abd`` is positive away from
the palm plane (mostly palmar), ``flex`` positive across the palm toward the little finger, ``rot``
positive in pronation (the pulp turns to face the finger pads).

Limits (:data:`HINGE_LIMITS`, radians) follow the active ranges of
``shared/notes/hand-and-objects.md`` A4: MCP flexion -30..90 deg, PIP 0..100, DIP 0..80, finger
abduction spreads per finger within the measured adjacent-finger spreads, thumb CMC palmar
abduction to 50, CMC flexion -20..25 (A4's 15 deg flexion plus some opposition slack), CMC
rotation -20..40, thumb MCP -10..55, IP -15..80.
"""

from __future__ import annotations

import functools
import math
from typing import overload

import numpy as np
import torch

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry.rotations import (
    axis_angle_to_matrix,
    quat_wxyz_multiply,
    quat_wxyz_to_axis_angle,
    rot6d_to_matrix,
)
from haoi_envs.hand.anatomy import JOINT_FRAMES

_D = math.pi / 180.0

_HINGE_SPECS: tuple[tuple[str, str, str, float, float], ...] = (
    # name, MANO joint, local axis, lower (deg), upper (deg)
    ("thumb_cmc_abd", "thumb1", "z", -10.0, 50.0),
    ("thumb_cmc_flex", "thumb1", "y", -20.0, 25.0),
    ("thumb_cmc_rot", "thumb1", "x", -20.0, 40.0),
    ("thumb_mcp_flex", "thumb2", "y", -10.0, 55.0),
    ("thumb_ip_flex", "thumb3", "y", -15.0, 80.0),
    ("index_mcp_abd", "index1", "z", -20.0, 15.0),
    ("index_mcp_flex", "index1", "y", -30.0, 90.0),
    ("index_pip_flex", "index2", "y", 0.0, 100.0),
    ("index_dip_flex", "index3", "y", 0.0, 80.0),
    ("middle_mcp_abd", "middle1", "z", -15.0, 15.0),
    ("middle_mcp_flex", "middle1", "y", -30.0, 90.0),
    ("middle_pip_flex", "middle2", "y", 0.0, 100.0),
    ("middle_dip_flex", "middle3", "y", 0.0, 80.0),
    ("ring_mcp_abd", "ring1", "z", -15.0, 20.0),
    ("ring_mcp_flex", "ring1", "y", -30.0, 90.0),
    ("ring_pip_flex", "ring2", "y", 0.0, 100.0),
    ("ring_dip_flex", "ring3", "y", 0.0, 80.0),
    ("little_mcp_abd", "little1", "z", -20.0, 30.0),
    ("little_mcp_flex", "little1", "y", -30.0, 90.0),
    ("little_pip_flex", "little2", "y", 0.0, 100.0),
    ("little_dip_flex", "little3", "y", 0.0, 80.0),
)

HINGE_NAMES: tuple[str, ...] = tuple(s[0] for s in _HINGE_SPECS)
"""The 21 hinge names: thumb (5), then index, middle, ring, little (4 each)."""

NUM_HINGES = 21

HINGE_JOINTS: tuple[str, ...] = tuple(s[1] for s in _HINGE_SPECS)
"""MANO joint (:data:`~haoi_envs.constants.MANO_JOINT_NAMES`) each hinge belongs to."""

HINGE_AXES: tuple[str, ...] = tuple(s[2] for s in _HINGE_SPECS)
"""Local axis (``x``, ``y`` or ``z`` of the digit's rest frame) of each hinge."""

HINGE_LIMITS: np.ndarray = np.array([[s[3] * _D, s[4] * _D] for s in _HINGE_SPECS])
"""(21, 2) lower and upper limit of each hinge, radians."""

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _joint_slots() -> np.ndarray:
    """(15, 3) hinge index of each MANO joint 1..15's up-to-3 factors (21 = identity pad)."""
    from haoi_envs.constants import MANO_JOINT_NAMES

    slots = np.full((15, 3), NUM_HINGES, dtype=np.int64)
    for k, name in enumerate(MANO_JOINT_NAMES[1:]):
        hs = [i for i, j in enumerate(HINGE_JOINTS) if j == name]
        slots[k, : len(hs)] = hs
    return slots


JOINT_HINGE_SLOTS: np.ndarray = _joint_slots()
"""(15, 3) for MANO joints 1..15, the hinges whose product is the joint rotation, in order
(21 pads with the identity)."""

_ONE_DOF = np.array([k for k in range(15) if (JOINT_HINGE_SLOTS[k] < NUM_HINGES).sum() == 1])
_TWO_DOF = np.array([k for k in range(15) if (JOINT_HINGE_SLOTS[k] < NUM_HINGES).sum() == 2])
_THREE_DOF = np.array([k for k in range(15) if (JOINT_HINGE_SLOTS[k] < NUM_HINGES).sum() == 3])


@functools.lru_cache(maxsize=16)
def _tensors(dtype: torch.dtype, device: torch.device) -> dict[str, torch.Tensor]:
    axes = np.zeros((NUM_HINGES, 3))
    for i, a in enumerate(HINGE_AXES):
        axes[i, _AXIS_INDEX[a]] = 1.0
    return {
        "axes": torch.as_tensor(axes, dtype=dtype, device=device),
        "slots": torch.as_tensor(JOINT_HINGE_SLOTS.reshape(-1), device=device),
        "frames": torch.as_tensor(JOINT_FRAMES[1:], dtype=dtype, device=device),
    }


def _as_float_tensor(x: object, what: str) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        if not x.is_floating_point():
            x = x.double()
        return x
    try:
        return torch.as_tensor(np.asarray(x, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise InvalidArgumentError(f"{what}: expected a float array, got {type(x).__name__}") from e


@overload
def hinges_to_pose(angles: torch.Tensor) -> torch.Tensor: ...


@overload
def hinges_to_pose(angles: np.ndarray) -> np.ndarray: ...


def hinges_to_pose(angles: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """MANO pose (15 x axis-angle) of the given hinge angles; exact and differentiable.

    Args:
        angles: (..., 21) hinge angles in :data:`HINGE_NAMES` order, radians (tensor or array).

    Returns:
        (..., 45) axis-angle of MANO joints 1..15 in the rest-aligned frame, same type as the
        input (numpy in, numpy float64 out).

    Raises:
        InvalidArgumentError: ``angles`` does not end in 21.
    """
    is_np = not isinstance(angles, torch.Tensor)
    a = _as_float_tensor(angles, "angles")
    if a.ndim < 1 or a.shape[-1] != NUM_HINGES:
        raise InvalidArgumentError(
            f"angles: expected shape (..., {NUM_HINGES}), got {tuple(a.shape)}"
        )
    t = _tensors(a.dtype, a.device)
    half = 0.5 * a[..., None]
    quats = torch.cat([torch.cos(half), torch.sin(half) * t["axes"]], -1)  # (..., 21, 4)
    ident = torch.zeros_like(quats[..., :1, :])
    ident[..., 0] = 1.0
    quats = torch.cat([quats, ident], -2)  # (..., 22, 4)
    q = quats[..., t["slots"], :].unflatten(-2, (15, 3))  # (..., 15, 3, 4)
    q = quat_wxyz_multiply(quat_wxyz_multiply(q[..., 0, :], q[..., 1, :]), q[..., 2, :])
    # Conjugating by the rest frame F rotates the quaternion's vector part by F.
    v = (t["frames"] @ q[..., 1:, None]).squeeze(-1)
    pose = quat_wxyz_to_axis_angle(torch.cat([q[..., :1], v], -1))  # (..., 15, 3)
    pose = pose.flatten(-2)
    return pose.detach().numpy() if is_np else pose


def _one_dof_y(m: torch.Tensor) -> torch.Tensor:
    return torch.atan2(m[..., 0, 2] - m[..., 2, 0], m[..., 0, 0] + m[..., 2, 2])


@overload
def pose_to_hinges(pose: torch.Tensor) -> torch.Tensor: ...


@overload
def pose_to_hinges(pose: np.ndarray) -> np.ndarray: ...


def pose_to_hinges(pose: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Hinge angles of a MANO pose: the exact inverse of :func:`hinges_to_pose` within limits.

    Each joint's local rotation ``F_k^T R_k F_k`` is decomposed in its hinge order (an Euler-style
    decomposition): ``Ry`` joints by ``atan2(R02 - R20, R00 + R22)``; MCPs ``Rz(a) Ry(b)`` by
    ``a = atan2(R10 - R01, R00 + R11)`` then ``b`` from ``Rz(-a) R``; the thumb CMC as z-y-x Euler
    angles. Poses that are not products of the hinges (e.g. MANO data) are projected: the
    rotation left over after the hinge factors is dropped. Angles are not clipped to the limits.

    Args:
        pose: (..., 45) axis-angle or (..., 90) 6D pose of MANO joints 1..15 (tensor or array).

    Returns:
        (..., 21) hinge angles in :data:`HINGE_NAMES` order, radians, same type as the input.

    Raises:
        InvalidArgumentError: ``pose`` does not end in 45 or 90.
    """
    is_np = not isinstance(pose, torch.Tensor)
    p = _as_float_tensor(pose, "pose")
    if p.ndim < 1 or p.shape[-1] not in (45, 90):
        raise InvalidArgumentError(
            f"pose: expected shape (..., 45) axis-angle or (..., 90) 6D, got {tuple(p.shape)}"
        )
    if p.shape[-1] == 45:
        r = axis_angle_to_matrix(p.unflatten(-1, (15, 3)))
    else:
        r = rot6d_to_matrix(p.unflatten(-1, (15, 6)))
    f = _tensors(p.dtype, p.device)["frames"]
    m = f.transpose(-1, -2) @ r @ f  # (..., 15, 3, 3) local rotations
    out = torch.zeros(*p.shape[:-1], NUM_HINGES + 1, dtype=p.dtype, device=p.device)
    s = torch.as_tensor(JOINT_HINGE_SLOTS, device=p.device)

    m1 = m[..., _ONE_DOF, :, :]
    out[..., s[_ONE_DOF, 0]] = _one_dof_y(m1)

    m2 = m[..., _TWO_DOF, :, :]
    a = torch.atan2(m2[..., 1, 0] - m2[..., 0, 1], m2[..., 0, 0] + m2[..., 1, 1])
    ca, sa = torch.cos(a), torch.sin(a)
    # Rz(-a) @ m: rows 0 and 2 are all the 1-DoF y formula needs.
    r0 = ca[..., None] * m2[..., 0, :] + sa[..., None] * m2[..., 1, :]
    r2 = m2[..., 2, :]
    b = torch.atan2(r0[..., 2] - r2[..., 0], r0[..., 0] + r2[..., 2])
    out[..., s[_TWO_DOF, 0]] = a
    out[..., s[_TWO_DOF, 1]] = b

    m3 = m[..., _THREE_DOF, :, :]
    cb = torch.sqrt(m3[..., 0, 0] ** 2 + m3[..., 1, 0] ** 2)
    out[..., s[_THREE_DOF, 0]] = torch.atan2(m3[..., 1, 0], m3[..., 0, 0])
    out[..., s[_THREE_DOF, 1]] = torch.atan2(-m3[..., 2, 0], cb)
    out[..., s[_THREE_DOF, 2]] = torch.atan2(m3[..., 2, 1], m3[..., 2, 2])
    out = out[..., :NUM_HINGES]
    return out.detach().numpy() if is_np else out


@overload
def clip_hinges(angles: torch.Tensor) -> torch.Tensor: ...


@overload
def clip_hinges(angles: np.ndarray) -> np.ndarray: ...


def clip_hinges(angles: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Clamps hinge angles to :data:`HINGE_LIMITS`.

    Args:
        angles: (..., 21) hinge angles, radians (tensor or array).

    Returns:
        (..., 21) clamped angles, same type as the input.
    """
    if isinstance(angles, torch.Tensor):
        lim = torch.as_tensor(HINGE_LIMITS, dtype=angles.dtype, device=angles.device)
        return torch.clamp(angles, lim[:, 0], lim[:, 1])
    return np.clip(np.asarray(angles, dtype=np.float64), HINGE_LIMITS[:, 0], HINGE_LIMITS[:, 1])
