"""Rotation representations and exact conversions between them (torch, batched, differentiable).

Every function accepts any number of leading dimensions ``(...)`` and keeps them. Conventions:

* axis-angle: a 3-vector whose direction is the rotation axis and whose norm is the angle
  (radians, right-handed). :func:`matrix_to_axis_angle` returns angles in ``[0, pi]``.
* rotation matrices act on column vectors: ``x' = R @ x``.
* quaternions are ``(w, x, y, z)`` (scalar first, MuJoCo's order); the ones returned have
  ``w >= 0``.
* the 6D form (Zhou et al. 2019, "On the continuity of rotation representations") is the first
  two *columns* of the matrix, concatenated: ``rot6d = [R[:, 0], R[:, 1]]``, shape ``(..., 6)``.
* Euler "xyz" angles ``(a, b, c)`` are intrinsic x then y then z:
  ``R = Rx(a) @ Ry(b) @ Rz(c)`` (MuJoCo's order for three hinges x, y, z on one body).

Small angles are handled with Taylor expansions selected by ``torch.where`` on *safe* inputs, so
values and gradients stay finite, exact at zero rotation. Each function has a numpy twin with a
``_np`` suffix (float64 in, float64 out) that runs the same code.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from haoi_envs.errors import InvalidArgumentError

SMALL_ANGLE_SQ = 1e-6
"""Squared angle (rad^2) below which series expansions replace the closed forms."""


def _check_last(x: torch.Tensor, what: str, shape: tuple[int, ...]) -> None:
    if x.ndim < len(shape) or tuple(x.shape[x.ndim - len(shape) :]) != shape:
        expected = "(..., " + ", ".join(str(s) for s in shape) + ")"
        raise InvalidArgumentError(f"{what}: expected shape {expected}, got {tuple(x.shape)}")


def skew(v: torch.Tensor) -> torch.Tensor:
    """The cross-product matrix ``[v]_x`` with ``[v]_x @ u == cross(v, u)``.

    Args:
        v: (..., 3) vectors.

    Returns:
        (..., 3, 3) skew-symmetric matrices.
    """
    _check_last(v, "v", (3,))
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).unflatten(-1, (3, 3))


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula ``R = I + A [k]_x + B [k]_x^2`` (A = sin t / t, B = (1 - cos t) / t^2).

    Args:
        aa: (..., 3) axis-angle vectors, radians.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    _check_last(aa, "axis-angle", (3,))
    t2 = (aa * aa).sum(-1)
    small = t2 < SMALL_ANGLE_SQ
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = torch.sqrt(t2s)
    a = torch.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, torch.sin(t) / t)
    b = torch.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - torch.cos(t)) / t2s)
    x, y, z = aa.unbind(-1)
    c = 1.0 - b * t2  # diagonal of I + B (k k^T - t^2 I), before the k k^T part
    bx, by, bz = b * x, b * y, b * z
    ax, ay, az = a * x, a * y, a * z
    bxy, bxz, byz = bx * y, bx * z, by * z
    m = torch.stack(
        [
            c + bx * x, bxy - az, bxz + ay,
            bxy + az, c + by * y, byz - ax,
            bxz - ay, byz + ax, c + bz * z,
        ],
        dim=-1,
    )  # fmt: skip
    return m.unflatten(-1, (3, 3))


def axis_angle_to_quat_wxyz(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle to unit quaternion.

    Args:
        aa: (..., 3) axis-angle vectors, radians.

    Returns:
        (..., 4) quaternions (w, x, y, z); ``w >= 0`` for angles up to pi.
    """
    _check_last(aa, "axis-angle", (3,))
    t2 = (aa * aa).sum(-1, keepdim=True)
    small = t2 < SMALL_ANGLE_SQ
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = torch.sqrt(t2s)
    s = torch.where(small, 0.5 - t2 / 48.0 + t2 * t2 / 3840.0, torch.sin(0.5 * t) / t)
    w = torch.where(small, 1.0 - t2 / 8.0 + t2 * t2 / 384.0, torch.cos(0.5 * t))
    return torch.cat([w, aa * s], dim=-1)


def quat_wxyz_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion to axis-angle with angle in ``[0, pi]`` (``q`` and ``-q`` agree).

    Args:
        q: (..., 4) quaternions (w, x, y, z); normalised here.

    Returns:
        (..., 3) axis-angle vectors, radians.
    """
    _check_last(q, "quaternion", (4,))
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, v = q[..., :1], q[..., 1:]
    n2 = (v * v).sum(-1, keepdim=True)
    small = n2 < SMALL_ANGLE_SQ
    n = torch.sqrt(torch.where(small, torch.ones_like(n2), n2))
    # angle / |v| = 2 atan2(|v|, w) / |v|; series in |v| for small rotations (w ~ 1 there).
    ws = torch.where(small, w, torch.ones_like(w))
    factor = torch.where(small, 2.0 / ws - 2.0 * n2 / (3.0 * ws**3), 2.0 * torch.atan2(n, w) / n)
    return v * factor


def matrix_to_quat_wxyz(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix to unit quaternion (Shepperd's method: best-conditioned of 4 candidates).

    Args:
        m: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) quaternions (w, x, y, z) with ``w >= 0``.
    """
    _check_last(m, "rotation matrix", (3, 3))
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.flatten(-2).unbind(-1)
    sq = torch.stack(
        [
            1.0 + m00 + m11 + m22,
            1.0 + m00 - m11 - m22,
            1.0 - m00 + m11 - m22,
            1.0 - m00 - m11 + m22,
        ],
        dim=-1,
    )  # 4 q_i^2 for i = w, x, y, z
    pos = sq > 0
    qa = torch.where(pos, torch.sqrt(torch.where(pos, sq, torch.ones_like(sq))), 0.0 * sq)
    cands = torch.stack(
        [
            torch.stack([qa[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01], dim=-1),
            torch.stack([m21 - m12, qa[..., 1] ** 2, m10 + m01, m02 + m20], dim=-1),
            torch.stack([m02 - m20, m10 + m01, qa[..., 2] ** 2, m12 + m21], dim=-1),
            torch.stack([m10 - m01, m20 + m02, m21 + m12, qa[..., 3] ** 2], dim=-1),
        ],
        dim=-2,
    )  # (..., 4, 4): row i is 2 q_i * q
    cands = cands / (2.0 * qa.clamp_min(0.1)).unsqueeze(-1)
    best = sq.argmax(dim=-1, keepdim=True)  # (..., 1)
    q = torch.gather(cands, -2, best.unsqueeze(-1).expand(*best.shape, 4)).squeeze(-2)
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_wxyz_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Quaternion to rotation matrix.

    Args:
        q: (..., 4) quaternions (w, x, y, z), any non-zero norm (normalised here).

    Returns:
        (..., 3, 3) rotation matrices.
    """
    _check_last(q, "quaternion", (4,))
    w, x, y, z = q.unbind(-1)
    s = 2.0 / (q * q).sum(-1)
    m = torch.stack(
        [
            1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w),
            s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w),
            s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y),
        ],
        dim=-1,
    )  # fmt: skip
    return m.unflatten(-1, (3, 3))


def quat_wxyz_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a * b`` (the rotation ``b`` first, then ``a``).

    Args:
        a: (..., 4) quaternions (w, x, y, z).
        b: (..., 4) quaternions, broadcastable with ``a``.

    Returns:
        (..., 4) quaternions.
    """
    _check_last(a, "quaternion a", (4,))
    _check_last(b, "quaternion b", (4,))
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def matrix_to_axis_angle(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix to axis-angle (through the quaternion; robust near 0 and near pi).

    Args:
        m: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) axis-angle vectors with angle in ``[0, pi]``.
    """
    return quat_wxyz_to_axis_angle(matrix_to_quat_wxyz(m))


def rot6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """6D form to rotation matrix by Gram-Schmidt on the two columns.

    Args:
        d6: (..., 6): the first column (3) then the second column (3); need not be orthonormal.

    Returns:
        (..., 3, 3) rotation matrices whose first column is ``normalize(d6[..., :3])``.
    """
    _check_last(d6, "rot6d", (6,))
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / torch.linalg.vector_norm(a1, dim=-1, keepdim=True)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / torch.linalg.vector_norm(a2, dim=-1, keepdim=True)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix to the 6D form (its first two columns).

    Args:
        m: (..., 3, 3) rotation matrices.

    Returns:
        (..., 6) ``[m[..., :, 0], m[..., :, 1]]``.
    """
    _check_last(m, "rotation matrix", (3, 3))
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def euler_xyz_to_matrix(angles: torch.Tensor) -> torch.Tensor:
    """Intrinsic x-y-z Euler angles to matrix: ``R = Rx(a) @ Ry(b) @ Rz(c)``.

    Args:
        angles: (..., 3) angles ``(a, b, c)``, radians.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    _check_last(angles, "euler angles", (3,))
    sa, sb, sc = torch.sin(angles).unbind(-1)
    ca, cb, cc = torch.cos(angles).unbind(-1)
    m = torch.stack(
        [
            cb * cc, -cb * sc, sb,
            ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb,
            sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb,
        ],
        dim=-1,
    )  # fmt: skip
    return m.unflatten(-1, (3, 3))


def matrix_to_euler_xyz(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix to intrinsic x-y-z Euler angles, the inverse of :func:`euler_xyz_to_matrix`.

    Angles are returned with ``b`` in ``[-pi/2, pi/2]`` and ``a, c`` in ``(-pi, pi]``. At gimbal
    lock (``|b| = pi/2``) only ``a + c`` (or ``a - c``) is defined; ``c = 0`` is returned.

    Args:
        m: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) angles ``(a, b, c)``, radians.
    """
    _check_last(m, "rotation matrix", (3, 3))
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12, m22 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2], m[..., 2, 2]
    cb2 = m00 * m00 + m01 * m01
    lock = cb2 < 1e-12
    cb = torch.sqrt(torch.where(lock, torch.ones_like(cb2), cb2))
    b = torch.atan2(m02, torch.where(lock, torch.zeros_like(cb), cb))
    a = torch.where(lock, torch.atan2(m10, m11) * torch.sign(m02), torch.atan2(-m12, m22))
    c = torch.where(lock, torch.zeros_like(a), torch.atan2(-m01, m00))
    return torch.stack([a, b, c], dim=-1)


def _np_twin(fn: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[np.ndarray], np.ndarray]:
    def twin(x: np.ndarray) -> np.ndarray:
        return fn(torch.as_tensor(np.asarray(x, dtype=np.float64))).numpy()

    twin.__name__ = fn.__name__ + "_np"
    twin.__qualname__ = twin.__name__
    twin.__doc__ = f"Numpy (float64) twin of :func:`{fn.__name__}`; same shapes and conventions."
    return twin


axis_angle_to_matrix_np = _np_twin(axis_angle_to_matrix)
matrix_to_axis_angle_np = _np_twin(matrix_to_axis_angle)
rot6d_to_matrix_np = _np_twin(rot6d_to_matrix)
matrix_to_rot6d_np = _np_twin(matrix_to_rot6d)
quat_wxyz_to_matrix_np = _np_twin(quat_wxyz_to_matrix)
matrix_to_quat_wxyz_np = _np_twin(matrix_to_quat_wxyz)
euler_xyz_to_matrix_np = _np_twin(euler_xyz_to_matrix)
matrix_to_euler_xyz_np = _np_twin(matrix_to_euler_xyz)
axis_angle_to_quat_wxyz_np = _np_twin(axis_angle_to_quat_wxyz)
quat_wxyz_to_axis_angle_np = _np_twin(quat_wxyz_to_axis_angle)
