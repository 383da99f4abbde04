"""Area-weighted surface point clouds of an object's parts, sampled in the part frames.

A base cloud is sampled once per ``(n, seed)`` on the part meshes (each point's part frame, its
face's outward normal, and whether it lies in a grasp region of its part) and kept read-only;
:meth:`~haoi_envs.objects.ArticulatedObject.sample_point_cloud` moves it to a joint state.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from haoi_envs.objects.grasp_region import GRASP_REGION_MARGIN, GraspRegion
from haoi_envs.objects.point_cloud import PointCloud

if TYPE_CHECKING:
    import trimesh

POINT_CLOUD_CACHE_SIZE = 8
"""Base point clouds kept per object (keyed by ``(n, seed)``)."""


def sample_surface(
    meshes: Sequence[trimesh.Trimesh],
    part_names: list[str],
    regions: Sequence[GraspRegion],
    n: int,
    seed: int,
) -> PointCloud:
    """Points sampled uniformly by area over the parts' surfaces, each in its part's frame.

    Args:
        meshes: the parts' meshes, each in its part frame (P).
        part_names: the part names, in part order (P).
        regions: the object's grasp regions (a point is graspable in one of its part's regions,
            inflated by ``GRASP_REGION_MARGIN``).
        n: number of points N.
        seed: sampling seed.

    Returns:
        A :class:`PointCloud` in the part frames (``points`` m, unit ``normals``), its arrays
        read-only.
    """
    tris = np.concatenate([np.asarray(m.triangles) for m in meshes])
    normals = np.concatenate([np.asarray(m.face_normals) for m in meshes])
    fpart = np.concatenate([np.full(len(m.faces), i) for i, m in enumerate(meshes)])
    area = np.concatenate([np.asarray(m.area_faces) for m in meshes])
    rng = np.random.default_rng(seed)
    face = rng.choice(len(tris), size=n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tris[face]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    pid = fpart[face]
    grasp = np.zeros(n, dtype=bool)
    for r in regions:
        sel = pid == part_names.index(r.part)
        grasp[sel] |= r.contains(pts[sel], GRASP_REGION_MARGIN)
    cloud = PointCloud(pts, normals[face], pid, grasp)
    for a in (cloud.points, cloud.normals, cloud.part_id, cloud.graspable):
        a.flags.writeable = False
    return cloud


class BaseClouds:
    """An object's base point clouds, the last :data:`POINT_CLOUD_CACHE_SIZE` ``(n, seed)`` kept."""

    def __init__(self) -> None:
        self._clouds: OrderedDict[tuple[int, int], PointCloud] = OrderedDict()

    def get(self, n: int, seed: int, sample: Callable[[], PointCloud]) -> PointCloud:
        """The base cloud of ``n`` points and ``seed``: the kept one, or ``sample()`` (the new
        cloud is kept, the least recently used dropped beyond the cache size)."""
        key = (n, seed)
        if key in self._clouds:
            self._clouds.move_to_end(key)
            return self._clouds[key]
        cloud = sample()
        self._clouds[key] = cloud
        if len(self._clouds) > POINT_CLOUD_CACHE_SIZE:
            self._clouds.popitem(last=False)
        return cloud
