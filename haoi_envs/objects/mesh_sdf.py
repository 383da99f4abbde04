"""Signed distance to a watertight triangle mesh: a fast numpy query and a torch SDF grid.

Sign convention: NEGATIVE inside, positive outside, metres (``trimesh.proximity.signed_distance``
uses the opposite sign). ``MeshSdf`` finds candidate triangles with a KD-tree over dense surface
samples (every face contributes its centroid) and takes the exact point-triangle distance to
the ``k`` nearest candidates; the sign comes from ``mesh.contains`` (ray tests). ``SdfGrid``
samples a ``MeshSdf`` on a regular grid once and interpolates trilinearly in torch, so mesh
parts have a differentiable SDF too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch
    import trimesh

SURFACE_SAMPLES = 30000
"""Random surface samples for the candidate-triangle KD-tree (plus one centroid per face)."""

CANDIDATES = 8
"""Nearest surface samples whose triangles are tested exactly."""

GRID_RESOLUTION = 40
"""Cells along each axis of a mesh's SDF grid (anisotropic, so thin parts stay resolved)."""

GRID_PAD_FRACTION = 0.05
"""Grid padding around the mesh bounds, as a fraction of the longest side (at least 1 cm)."""


class MeshSdf:
    """Signed distance queries against one watertight mesh.

    Args:
        mesh: watertight mesh (its own frame).
        seed: sampling seed (deterministic results).
    """

    def __init__(self, mesh: trimesh.Trimesh, seed: int = 0):
        from scipy.spatial import cKDTree

        self.mesh = mesh
        tri = np.asarray(mesh.triangles)  # (F, 3, 3)
        rng = np.random.default_rng(seed)
        area = np.asarray(mesh.area_faces)
        n = SURFACE_SAMPLES
        face = rng.choice(len(tri), size=n, p=area / area.sum())
        u, v = rng.random((2, n))
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        pts = tri[face, 0] + u[:, None] * (tri[face, 1] - tri[face, 0])
        pts += v[:, None] * (tri[face, 2] - tri[face, 0])
        self._sample_face = np.concatenate([face, np.arange(len(tri))])
        self._tree = cKDTree(np.concatenate([pts, tri.mean(axis=1)]))
        self._tri = tri

    def unsigned(self, points: np.ndarray) -> np.ndarray:
        """Distance of ``(N, 3)`` points to the surface, metres ``(N,)``."""
        import trimesh

        k = min(CANDIDATES, len(self._sample_face))
        _, idx = self._tree.query(points, k=k)
        idx = idx.reshape(len(points), k)
        faces = self._sample_face[idx]  # (N, k)
        tri = self._tri[faces.reshape(-1)]
        rep = np.repeat(points, k, axis=0)
        closest = trimesh.triangles.closest_point(tri, rep)
        d = np.linalg.norm(closest - rep, axis=1).reshape(len(points), k)
        return d.min(axis=1)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of ``(N, 3)`` points, negative inside, metres ``(N,)``."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0)
        d = self.unsigned(points)
        inside = self.mesh.contains(points)
        return np.where(inside, -d, d)


@dataclass(frozen=True, eq=False)
class SdfGrid:
    """A regular grid of signed distances with trilinear interpolation.

    Outside the grid the value at the nearest grid point plus the distance to the grid box is
    returned (continuous, positive far away).

    Attributes:
        lo: ``(3,)`` grid origin (first sample), metres.
        spacing: ``(3,)`` cell size per axis, metres.
        values: ``(Gx, Gy, Gz)`` signed distances at the grid points, metres.
    """

    lo: np.ndarray
    spacing: np.ndarray
    values: np.ndarray

    @classmethod
    def from_sdf(cls, sdf: MeshSdf, resolution: int = GRID_RESOLUTION) -> SdfGrid:
        """Samples ``sdf`` on a ``resolution``-cell-per-axis grid over its padded mesh bounds."""
        b = np.asarray(sdf.mesh.bounds)
        pad = max(0.01, GRID_PAD_FRACTION * float((b[1] - b[0]).max()))
        lo = b[0] - pad
        h = (b[1] - b[0] + 2 * pad) / resolution
        shape = np.full(3, resolution + 1)
        axes = [lo[i] + h[i] * np.arange(shape[i]) for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return cls(lo, h, sdf(pts).reshape(tuple(shape)))

    @property
    def hi(self) -> np.ndarray:
        """``(3,)`` last grid point, metres."""
        return self.lo + self.spacing * (np.asarray(self.values.shape) - 1)

    def query_torch(self, points: torch.Tensor) -> torch.Tensor:
        """Interpolated SDF of ``(..., 3)`` points (differentiable in points) -> ``(...)``."""
        import torch

        dt = points.dtype
        lo = torch.as_tensor(self.lo, dtype=dt)
        hi = torch.as_tensor(self.hi, dtype=dt)
        vals = torch.as_tensor(self.values, dtype=dt)
        clamped = torch.maximum(torch.minimum(points, hi), lo)
        excess = points - clamped
        outside = torch.sqrt(torch.clamp((excess * excess).sum(-1), min=1e-18))
        outside = torch.where((excess != 0).any(-1), outside, torch.zeros_like(outside))
        g = (clamped - lo) / torch.as_tensor(self.spacing, dtype=dt)
        shape = torch.as_tensor(self.values.shape)
        i0 = torch.minimum(torch.floor(g).long(), shape - 2).clamp(min=0)
        f = g - i0.to(dt)
        _, gy, gz = self.values.shape
        flat = vals.reshape(-1)
        out = torch.zeros(points.shape[:-1], dtype=dt)
        for dx in (0, 1):
            wx = f[..., 0] if dx else 1 - f[..., 0]
            for dy in (0, 1):
                wy = f[..., 1] if dy else 1 - f[..., 1]
                for dz in (0, 1):
                    wz = f[..., 2] if dz else 1 - f[..., 2]
                    idx = ((i0[..., 0] + dx) * gy + (i0[..., 1] + dy)) * gz + (i0[..., 2] + dz)
                    out = out + wx * wy * wz * flat[idx]
        return out + outside

    def query(self, points: np.ndarray) -> np.ndarray:
        """Numpy version of :meth:`query_torch` for ``(N, 3)`` points -> ``(N,)``."""
        import torch

        with torch.no_grad():
            return self.query_torch(torch.as_tensor(points, dtype=torch.float64)).numpy()
