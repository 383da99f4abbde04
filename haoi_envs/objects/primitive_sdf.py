"""Analytic signed distances of box, cylinder, capsule and sphere primitives (numpy and torch).

Sign convention (the whole of ``haoi_envs.objects``): NEGATIVE inside, positive outside, metres.
All functions take points already expressed in the primitive's own frame, with a leading
primitive axis ``K`` (sizes ``(K, d)``) so many primitives are evaluated at once. Union of
primitives is the minimum, exact outside and a lower bound of the depth inside.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

_EPS2 = 1e-18
"""Squared-norm floor that keeps torch gradients finite at zero-length vectors."""


def box_sdf(local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Box SDF. ``local (K, N, 3)``, ``half (K, 3)`` half extents -> ``(K, N)``."""
    q = np.abs(local) - half[:, None, :]
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


def cylinder_sdf(local: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Cylinder (along z) SDF. ``size (K, 2)`` = (radius, half length) -> ``(K, N)``."""
    dr = np.hypot(local[..., 0], local[..., 1]) - size[:, None, 0]
    dz = np.abs(local[..., 2]) - size[:, None, 1]
    return np.minimum(np.maximum(dr, dz), 0.0) + np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))


def capsule_sdf(local: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Capsule (along z) SDF. ``size (K, 2)`` = (radius, half length) -> ``(K, N)``."""
    h = size[:, None, 1]
    z = local[..., 2] - np.clip(local[..., 2], -h, h)
    return np.sqrt(local[..., 0] ** 2 + local[..., 1] ** 2 + z**2) - size[:, None, 0]


def sphere_sdf(local: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Sphere SDF. ``size (K, 1)`` = (radius,) -> ``(K, N)``."""
    return np.linalg.norm(local, axis=-1) - size[:, None, 0]


def _norm_t(x: torch.Tensor) -> torch.Tensor:
    import torch

    return torch.sqrt(torch.clamp((x * x).sum(-1), min=_EPS2))


def box_sdf_torch(local: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Torch box SDF. ``local (..., K, N, 3)``, ``half (K, 3)`` -> ``(..., K, N)``."""
    import torch

    q = local.abs() - half[:, None, :]
    outside = _norm_t(torch.clamp(q, min=0.0))
    outside = torch.where((q > 0).any(-1), outside, torch.zeros_like(outside))
    inside = torch.clamp(q.amax(-1), max=0.0)
    return outside + inside


def cylinder_sdf_torch(local: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """Torch cylinder SDF. ``size (K, 2)`` -> ``(..., K, N)``."""
    import torch

    dr = _norm_t(local[..., :2]) - size[:, None, 0]
    dz = local[..., 2].abs() - size[:, None, 1]
    outer = torch.stack([torch.clamp(dr, min=0.0), torch.clamp(dz, min=0.0)], -1)
    out = _norm_t(outer)
    out = torch.where((dr > 0) | (dz > 0), out, torch.zeros_like(out))
    return torch.clamp(torch.maximum(dr, dz), max=0.0) + out


def capsule_sdf_torch(local: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """Torch capsule SDF. ``size (K, 2)`` -> ``(..., K, N)``."""
    import torch

    h = size[:, None, 1]
    z = local[..., 2] - torch.maximum(torch.minimum(local[..., 2], h), -h)
    v = torch.stack([local[..., 0], local[..., 1], z], -1)
    return _norm_t(v) - size[:, None, 0]


def sphere_sdf_torch(local: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """Torch sphere SDF. ``size (K, 1)`` -> ``(..., K, N)``."""
    return _norm_t(local) - size[:, None, 0]


SDF_NUMPY = {"box": box_sdf, "cylinder": cylinder_sdf, "capsule": capsule_sdf, "sphere": sphere_sdf}
SDF_TORCH = {
    "box": box_sdf_torch,
    "cylinder": cylinder_sdf_torch,
    "capsule": capsule_sdf_torch,
    "sphere": sphere_sdf_torch,
}
ANALYTIC_KINDS: tuple[str, ...] = tuple(SDF_NUMPY)
