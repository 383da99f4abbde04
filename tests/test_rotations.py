"""Rotation conversions: conventions, round trips (incl. near 0 and pi), gradients, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry import rotations as rt

DT = torch.float64


def _random_axis_angle(n: int, max_angle: float = math.pi, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    axis = torch.randn(n, 3, generator=g, dtype=DT)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return axis * torch.rand(n, 1, generator=g, dtype=DT) * max_angle


def _assert_rotation(m: torch.Tensor, tol: float = 1e-12) -> None:
    eye = torch.eye(3, dtype=m.dtype).expand_as(m)
    assert torch.allclose(m @ m.transpose(-1, -2), eye, atol=tol)
    assert torch.allclose(torch.linalg.det(m), torch.ones(m.shape[:-2], dtype=m.dtype), atol=tol)


def test_axis_angle_matches_scipy_and_round_trips():
    aa = _random_axis_angle(500, math.pi - 1e-3)
    m = rt.axis_angle_to_matrix(aa)
    ref = torch.as_tensor(Rotation.from_rotvec(aa.numpy()).as_matrix())
    assert torch.allclose(m, ref, atol=1e-13)
    assert torch.allclose(rt.matrix_to_axis_angle(m), aa, atol=1e-10)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-4, 1e-3, 0.5])
def test_axis_angle_small_angles(angle):
    axis = torch.tensor([0.3, -0.5, 0.8], dtype=DT)
    aa = axis / axis.norm() * angle
    m = rt.axis_angle_to_matrix(aa)
    ref = torch.as_tensor(Rotation.from_rotvec(aa.numpy()).as_matrix())
    assert torch.allclose(m, ref, atol=1e-15)
    assert torch.allclose(rt.matrix_to_axis_angle(m), aa, atol=1e-12)
    q = rt.axis_angle_to_quat_wxyz(aa)
    assert torch.allclose(rt.quat_wxyz_to_axis_angle(q), aa, atol=1e-15)


@pytest.mark.parametrize("delta", [0.0, 1e-9, 1e-6, 1e-3])
def test_axis_angle_near_pi(delta):
    axes = torch.tensor([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, -0.8, 0], [1, 1, 1]], dtype=DT)
    aa = axes / axes.norm(dim=-1, keepdim=True) * (math.pi - delta)
    m = rt.axis_angle_to_matrix(aa)
    back = rt.matrix_to_axis_angle(m)
    assert torch.all(back.norm(dim=-1) <= math.pi + 1e-12)
    assert torch.allclose(rt.axis_angle_to_matrix(back), m, atol=1e-12)
    if delta >= 1e-6:  # away from pi itself, the axis direction is unique
        assert torch.allclose(back, aa, atol=1e-7)


def test_quaternion_round_trip_and_sign():
    aa = _random_axis_angle(300)
    m = rt.axis_angle_to_matrix(aa)
    q = rt.matrix_to_quat_wxyz(m)
    assert torch.all(q[:, 0] >= 0)
    assert torch.allclose(q.norm(dim=-1), torch.ones(300, dtype=DT), atol=1e-14)
    ref = Rotation.from_matrix(m.numpy()).as_quat()  # scalar last
    ref = np.concatenate([ref[:, 3:], ref[:, :3]], 1)
    ref *= np.sign(ref[:, :1])
    assert np.allclose(q.numpy(), ref, atol=1e-12)
    assert torch.allclose(rt.quat_wxyz_to_matrix(q), m, atol=1e-13)
    assert torch.allclose(rt.quat_wxyz_to_matrix(-3.0 * q), m, atol=1e-13)  # any norm, any sign


def test_quaternion_product_composes_rotations():
    a, b = _random_axis_angle(50, seed=1), _random_axis_angle(50, seed=2)
    qa, qb = rt.axis_angle_to_quat_wxyz(a), rt.axis_angle_to_quat_wxyz(b)
    prod = rt.quat_wxyz_to_matrix(rt.quat_wxyz_multiply(qa, qb))
    assert torch.allclose(prod, rt.axis_angle_to_matrix(a) @ rt.axis_angle_to_matrix(b), atol=1e-13)


def test_rot6d_is_first_two_columns_and_orthonormalises():
    m = rt.axis_angle_to_matrix(_random_axis_angle(100))
    d6 = rt.matrix_to_rot6d(m)
    assert torch.equal(d6[:, :3], m[:, :, 0])
    assert torch.equal(d6[:, 3:], m[:, :, 1])
    assert torch.allclose(rt.rot6d_to_matrix(d6), m, atol=1e-13)
    noisy = 2.5 * d6 + 0.05 * torch.randn(100, 6, dtype=DT)
    r = rt.rot6d_to_matrix(noisy)
    _assert_rotation(r)
    first = noisy[:, :3] / noisy[:, :3].norm(dim=-1, keepdim=True)
    assert torch.allclose(r[:, :, 0], first, atol=1e-14)


def test_euler_xyz_convention_is_intrinsic_x_then_y_then_z():
    a, b, c = 0.3, -0.7, 1.9
    x, y, z = (torch.tensor([v], dtype=DT) for v in (a, b, c))
    rx = rt.axis_angle_to_matrix(torch.tensor([[a, 0, 0]], dtype=DT))
    ry = rt.axis_angle_to_matrix(torch.tensor([[0, b, 0]], dtype=DT))
    rz = rt.axis_angle_to_matrix(torch.tensor([[0, 0, c]], dtype=DT))
    m = rt.euler_xyz_to_matrix(torch.stack([x, y, z], -1))
    assert torch.allclose(m, rx @ ry @ rz, atol=1e-14)
    ref = Rotation.from_euler("XYZ", [a, b, c]).as_matrix()  # scipy: upper case = intrinsic
    assert np.allclose(m[0].numpy(), ref, atol=1e-14)


def test_euler_round_trip_and_gimbal_lock():
    m = rt.axis_angle_to_matrix(_random_axis_angle(300))
    e = rt.matrix_to_euler_xyz(m)
    assert torch.all(e[:, 1].abs() <= math.pi / 2 + 1e-12)
    assert torch.allclose(rt.euler_xyz_to_matrix(e), m, atol=1e-12)
    angles = torch.tensor([[0.4, math.pi / 2, 0.3], [-1.0, -math.pi / 2, 0.5]], dtype=DT)
    locked = rt.euler_xyz_to_matrix(angles)
    back = rt.matrix_to_euler_xyz(locked)
    assert torch.allclose(back[:, 2], torch.zeros(2, dtype=DT))
    assert torch.allclose(rt.euler_xyz_to_matrix(back), locked, atol=1e-12)


def test_leading_dims_are_kept():
    aa = _random_axis_angle(24).view(2, 3, 4, 3)
    m = rt.axis_angle_to_matrix(aa)
    assert m.shape == (2, 3, 4, 3, 3)
    assert rt.matrix_to_axis_angle(m).shape == (2, 3, 4, 3)
    assert rt.matrix_to_quat_wxyz(m).shape == (2, 3, 4, 4)
    assert rt.matrix_to_rot6d(m).shape == (2, 3, 4, 6)
    assert rt.matrix_to_euler_xyz(m).shape == (2, 3, 4, 3)
    assert torch.allclose(m[1, 2, 3], rt.axis_angle_to_matrix(aa[1, 2, 3]))


def test_gradients_are_finite_at_zero_and_match_finite_differences():
    zero = torch.zeros(2, 3, dtype=DT, requires_grad=True)
    assert torch.autograd.gradcheck(rt.axis_angle_to_matrix, (zero,))
    small = (1e-5 * torch.randn(2, 3, dtype=DT)).requires_grad_()
    assert torch.autograd.gradcheck(rt.axis_angle_to_matrix, (small,))
    aa = _random_axis_angle(3, 3.0, seed=5).requires_grad_()
    assert torch.autograd.gradcheck(rt.axis_angle_to_matrix, (aa,))
    assert torch.autograd.gradcheck(lambda x: rt.matrix_to_axis_angle(rt.axis_angle_to_matrix(x)),
                                    (aa,))  # fmt: skip
    d6 = torch.randn(3, 6, dtype=DT, requires_grad=True)
    assert torch.autograd.gradcheck(rt.rot6d_to_matrix, (d6,))
    e = torch.randn(3, 3, dtype=DT, requires_grad=True)
    assert torch.autograd.gradcheck(rt.euler_xyz_to_matrix, (e,))
    eye = torch.eye(3, dtype=DT).repeat(2, 1, 1).requires_grad_()
    (g,) = torch.autograd.grad(rt.matrix_to_axis_angle(eye).sum(), eye)
    assert torch.isfinite(g).all()


def test_numpy_twins_match_torch():
    aa = _random_axis_angle(20).numpy()
    m = rt.axis_angle_to_matrix_np(aa)
    assert isinstance(m, np.ndarray) and m.dtype == np.float64
    assert np.allclose(m, rt.axis_angle_to_matrix(torch.as_tensor(aa)).numpy())
    assert np.allclose(rt.matrix_to_axis_angle_np(m), aa, atol=1e-10)
    assert np.allclose(rt.euler_xyz_to_matrix_np(rt.matrix_to_euler_xyz_np(m)), m, atol=1e-12)
    assert np.allclose(rt.quat_wxyz_to_matrix_np(rt.matrix_to_quat_wxyz_np(m)), m, atol=1e-12)
    assert np.allclose(rt.rot6d_to_matrix_np(rt.matrix_to_rot6d_np(m)), m, atol=1e-12)


@pytest.mark.parametrize(
    ("fn", "bad"),
    [
        (rt.axis_angle_to_matrix, torch.zeros(4, 4)),
        (rt.matrix_to_axis_angle, torch.zeros(3, 4)),
        (rt.rot6d_to_matrix, torch.zeros(5)),
        (rt.quat_wxyz_to_matrix, torch.zeros(3)),
        (rt.euler_xyz_to_matrix, torch.zeros(2)),
    ],
)
def test_wrong_shapes_raise(fn, bad):
    with pytest.raises(InvalidArgumentError, match="expected shape"):
        fn(bad)
