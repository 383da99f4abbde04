"""Rigid-transform helpers for the articulated objects (numpy and torch).

Quaternions are ``(w, x, y, z)`` (MuJoCo's order), rotation matrices act on column vectors, and a
pose is a 4x4 homogeneous matrix ``[[R, t], [0, 1]]`` mapping child-frame points into the parent
frame: ``p_parent = R @ p_child + t``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    import torch

IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
"""The identity rotation as a ``(w, x, y, z)`` quaternion."""


def quat_to_matrix(quat: ArrayLike) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Args:
        quat: ``(..., 4)`` quaternions ``(w, x, y, z)``; normalised here.

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty((*q.shape[:-1], 3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(rot: ArrayLike) -> np.ndarray:
    """The unit quaternion ``(w, x, y, z)`` (with ``w >= 0``) of a 3x3 rotation matrix.

    Args:
        rot: ``(3, 3)`` rotation matrix.

    Returns:
        ``(4,)`` quaternion.
    """
    m = np.asarray(rot, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = np.asarray(q)
    out /= np.linalg.norm(out)
    return -out if out[0] < 0 else out


def axis_angle_matrix(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Rotation matrices about a unit axis (Rodrigues).

    Args:
        axis: ``(3,)`` unit axis.
        angle: ``(...)`` angles, radians.

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    a = np.asarray(axis, dtype=np.float64)
    t = np.asarray(angle, dtype=np.float64)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    s, c = np.sin(t)[..., None, None], np.cos(t)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> np.ndarray:
    """The quaternion ``(w, x, y, z)`` of a rotation by ``angle`` radians about a unit axis."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a])


def rpy_to_matrix(rpy: ArrayLike) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) to the rotation ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in np.asarray(rpy, dtype=np.float64))
    rx = axis_angle_matrix((1.0, 0.0, 0.0), r)
    ry = axis_angle_matrix((0.0, 1.0, 0.0), p)
    rz = axis_angle_matrix((0.0, 0.0, 1.0), y)
    return rz @ ry @ rx


def pose_matrix(pos: ArrayLike, quat_wxyz: ArrayLike | None = None) -> np.ndarray:
    """The 4x4 pose of a translation ``(3,)`` (metres) and a rotation quaternion ``(4,)``."""
    t = np.eye(4)
    if quat_wxyz is not None:
        t[:3, :3] = quat_to_matrix(quat_wxyz)
    t[:3, 3] = np.asarray(pos, dtype=np.float64)
    return t


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of ``(..., 4, 4)`` rigid poses."""
    r = pose[..., :3, :3]
    t = pose[..., :3, 3]
    out = np.zeros_like(pose)
    rt = np.swapaxes(r, -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t)
    out[..., 3, 3] = 1.0
    return out


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Applies a ``(4, 4)`` pose to ``(N, 3)`` points."""
    return points @ pose[:3, :3].T + pose[:3, 3]


def frame_from_z(z_axis: ArrayLike, x_hint: ArrayLike | None = None) -> np.ndarray:
    """A right-handed rotation whose third column is ``z_axis``.

    Args:
        z_axis: ``(3,)`` direction of the new z axis (normalised here).
        x_hint: ``(3,)`` direction the new x axis should follow as closely as possible; a
            world axis least aligned with ``z_axis`` when omitted or parallel to it.

    Returns:
        ``(3, 3)`` rotation matrix with columns ``x, y, z``.
    """
    z = np.asarray(z_axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    hint = None if x_hint is None else np.asarray(x_hint, dtype=np.float64)
    if hint is None or np.linalg.norm(np.cross(hint, z)) < 1e-6:
        hint = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = hint - np.dot(hint, z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def axis_angle_matrix_torch(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Torch Rodrigues rotation, differentiable in ``angle``.

    Args:
        axis: ``(3,)`` unit axis.
        angle: ``(...)`` angles, radians.

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    import torch

    a = axis.to(angle)
    zero = torch.zeros((), dtype=angle.dtype)
    k = torch.stack(
        [
            torch.stack([zero, -a[2], a[1]]),
            torch.stack([a[2], zero, -a[0]]),
            torch.stack([-a[1], a[0], zero]),
        ]
    )
    s, c = torch.sin(angle)[..., None, None], torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=angle.dtype)
    return eye + s * k + (1.0 - c) * (k @ k)
