"""Per-part signed distances of an object (numpy and torch), from its packed primitives.

Sign convention: NEGATIVE inside, positive outside, metres. Analytic primitives (box, cylinder,
capsule, sphere) are evaluated in closed form, all primitives of a kind at once; a part's mesh
primitives are merged into one watertight mesh whose distance comes from :class:`MeshSdf` (numpy)
or a trilinear :class:`SdfGrid` (torch, differentiable). A part's distance is the minimum over
its primitives; the object's is the minimum over parts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects.mesh_sdf import MeshSdf, SdfGrid
from haoi_envs.objects.part import Part
from haoi_envs.objects.primitive_mesh import primitive_mesh, union_mesh
from haoi_envs.objects.primitive_sdf import ANALYTIC_KINDS, SDF_NUMPY, SDF_TORCH

CHUNK = 8192
"""Points per numpy evaluation chunk (bounds memory at K x CHUNK x 3)."""


class PartSdf:
    """Signed-distance evaluator for a tuple of parts.

    Args:
        parts: the object's parts.
    """

    def __init__(self, parts: tuple[Part, ...]):
        self.num_parts = len(parts)
        self.groups: dict[str, dict[str, np.ndarray]] = {}
        order: list[int] = []  # part index per row of the concatenated (K, N) distances
        for kind in ANALYTIC_KINDS:
            rows = [
                (i, p) for i, part in enumerate(parts) for p in part.primitives if p.kind == kind
            ]
            if not rows:
                continue
            self.groups[kind] = {
                "part": np.array([i for i, _ in rows]),
                "pose": np.stack([p.pose for _, p in rows]),
                "size": np.stack([p.size for _, p in rows]),
            }
            order += [i for i, _ in rows]
        order_arr = np.asarray(order, dtype=int)
        self.rows_of_part = [np.flatnonzero(order_arr == i) for i in range(len(parts))]
        self._mesh_prims = [tuple(p for p in part.primitives if p.kind == "mesh") for part in parts]
        self._mesh_sdf: dict[int, MeshSdf] = {}
        self._grids: dict[int, SdfGrid] = {}
        self._torch_cache: dict[torch.dtype, dict] = {}

    @property
    def mesh_parts(self) -> list[int]:
        """Indices of the parts with mesh primitives."""
        return [i for i, m in enumerate(self._mesh_prims) if m]

    def mesh_sdf(self, i: int) -> MeshSdf:
        """The (cached) exact-distance evaluator of part ``i``'s mesh primitives."""
        if i not in self._mesh_sdf:
            mesh = union_mesh([primitive_mesh(p) for p in self._mesh_prims[i]])
            self._mesh_sdf[i] = MeshSdf(mesh)
        return self._mesh_sdf[i]

    def grid(self, i: int) -> SdfGrid:
        """The (cached) torch SDF grid of part ``i``'s mesh primitives."""
        if i not in self._grids:
            self._grids[i] = SdfGrid.from_sdf(self.mesh_sdf(i))
        return self._grids[i]

    def distances(self, points: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Per-part signed distances.

        Args:
            points: ``(N, 3)`` object-frame points, metres.
            poses: ``(P, 4, 4)`` part poses.

        Returns:
            ``(P, N)`` signed distances, metres.
        """
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise InvalidArgumentError(f"points must have shape (N, 3), got {points.shape}")
        out = np.empty((self.num_parts, len(points)))
        for s in range(0, len(points), CHUNK):
            out[:, s : s + CHUNK] = self._distances_chunk(points[s : s + CHUNK], poses)
        return out

    def _distances_chunk(self, x: np.ndarray, poses: np.ndarray) -> np.ndarray:
        rows = []
        for kind, g in self.groups.items():
            w = poses[g["part"]] @ g["pose"]  # (K, 4, 4) primitive poses in the object frame
            local = (x[None] - w[:, None, :3, 3]) @ w[:, :3, :3]  # (K, N, 3) primitive frames
            rows.append(SDF_NUMPY[kind](local, g["size"]))
        all_rows = np.concatenate(rows) if rows else np.zeros((0, len(x)))
        out = np.full((self.num_parts, len(x)), np.inf)
        for i, r in enumerate(self.rows_of_part):
            if len(r):
                out[i] = all_rows[r].min(axis=0)
            if self._mesh_prims[i]:
                local = (x - poses[i, :3, 3]) @ poses[i, :3, :3]
                out[i] = np.minimum(out[i], self.mesh_sdf(i)(local))
        return out

    def _torch_groups(self, dtype: torch.dtype) -> dict:
        import torch

        if dtype not in self._torch_cache:
            self._torch_cache[dtype] = {
                k: {
                    "part": torch.as_tensor(g["part"]),
                    "pose": torch.as_tensor(g["pose"], dtype=dtype),
                    "size": torch.as_tensor(g["size"], dtype=dtype),
                }
                for k, g in self.groups.items()
            }
        return self._torch_cache[dtype]

    def distances_torch(self, points: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Per-part signed distances in torch, differentiable in ``points`` (and ``poses``).

        Args:
            points: ``(..., N, 3)`` object-frame points, metres.
            poses: ``(..., P, 4, 4)`` part poses (batch dims broadcast with ``points``').

        Returns:
            ``(..., P, N)`` signed distances, metres.
        """
        import torch

        if points.shape[-1] != 3 or poses.shape[-3:] != (self.num_parts, 4, 4):
            raise InvalidArgumentError(
                f"need points (..., N, 3) and part poses (..., {self.num_parts}, 4, 4), got "
                f"{tuple(points.shape)} and {tuple(poses.shape)}"
            )
        poses = poses.to(points.dtype)
        rows = []
        for kind, g in self._torch_groups(points.dtype).items():
            w = poses[..., g["part"], :, :] @ g["pose"]  # (..., K, 4, 4)
            rel = points.unsqueeze(-3) - w[..., :3, 3].unsqueeze(-2)  # (..., K, N, 3)
            local = rel @ w[..., :3, :3]
            rows.append(SDF_TORCH[kind](local, g["size"]))
        all_rows = torch.cat(rows, -2) if rows else None
        per_part = []
        for i, r in enumerate(self.rows_of_part):
            d = None
            if len(r):
                assert all_rows is not None, "a part with rows means some rows"
                d = all_rows[..., torch.as_tensor(r), :].amin(-2)
            if self._mesh_prims[i]:
                rot, t = poses[..., i, :3, :3], poses[..., i, :3, 3]
                local = (points - t.unsqueeze(-2)) @ rot
                dm = self.grid(i).query_torch(local)
                d = dm if d is None else torch.minimum(d, dm)
            per_part.append(d)
        return torch.stack(torch.broadcast_tensors(*per_part), -2)
