"""Triangle meshes of primitives and watertight part meshes (boolean union with manifold3d)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects.primitive import Primitive

CYLINDER_SECTIONS = 32
"""Facets around a cylinder's circumference (radial error 0.5% of the radius)."""

CAPSULE_COUNT = (16, 8)
"""Capsule tessellation (around, along) for ``trimesh.creation.capsule``."""

SPHERE_SUBDIVISIONS = 2
"""Icosphere subdivisions for spheres."""


def watertight_copy(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A watertight version of a loaded mesh.

    Vertices are merged and holes filled; a mesh that is still not watertight (open shells, as
    in many scanned or PartNet-Mobility pieces) is replaced by its convex hull.
    """
    import trimesh

    m = mesh.copy()
    m.merge_vertices()
    if not m.is_watertight:
        trimesh.repair.fill_holes(m)
    if not m.is_watertight or not m.is_volume:
        m = m.convex_hull
    if m.volume < 0:
        m.invert()
    return m


def primitive_mesh(prim: Primitive) -> trimesh.Trimesh:
    """The watertight triangle mesh of a primitive, in its part frame."""
    import trimesh

    # round shapes are built at unit radius and scaled: trimesh merges the near-pole vertices of
    # millimetre-sized capsules and spheres into non-manifold meshes otherwise
    r = float(prim.size[0])
    if prim.kind == "box":
        m = trimesh.creation.box(extents=2.0 * prim.size)
    elif prim.kind == "cylinder":
        m = trimesh.creation.cylinder(
            radius=1.0, height=2.0 * prim.size[1] / r, sections=CYLINDER_SECTIONS
        )
        m.apply_scale(r)
    elif prim.kind == "capsule" and prim.size[1] > 0:
        m = trimesh.creation.capsule(height=2.0 * prim.size[1] / r, radius=1.0, count=CAPSULE_COUNT)
        m.apply_scale(r)
    elif prim.kind in ("capsule", "sphere"):
        m = trimesh.creation.icosphere(SPHERE_SUBDIVISIONS, radius=1.0)
        m.apply_scale(r)
    else:
        assert prim.mesh is not None, "Primitive checks that a mesh primitive has its mesh"
        m = watertight_copy(prim.mesh)
    m.apply_transform(prim.pose)
    return m


def union_mesh(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union of watertight meshes (manifold3d engine); the result is watertight.

    Raises:
        InvalidArgumentError: the union is empty or not watertight.
    """
    import trimesh

    if len(meshes) == 1:
        out = meshes[0].copy()
    else:
        out = trimesh.boolean.union(meshes, engine="manifold")
    if not out.is_watertight or out.volume <= 0:
        raise InvalidArgumentError(
            f"union of {len(meshes)} primitives is not a watertight volume "
            f"(watertight={out.is_watertight}, volume={out.volume:.3g})"
        )
    return out


def part_mesh(primitives: tuple[Primitive, ...]) -> trimesh.Trimesh:
    """Watertight mesh of a part: the union of its primitives' meshes, in the part frame."""
    return union_mesh([primitive_mesh(p) for p in primitives])


def primitive_bounds(prim: Primitive, pose: np.ndarray) -> np.ndarray:
    """Exact axis-aligned bounds of a primitive placed by a part pose.

    Args:
        prim: the primitive.
        pose: ``(4, 4)`` pose of its part frame.

    Returns:
        ``(2, 3)`` min and max corners, metres.
    """
    t = pose @ prim.pose
    r, c = t[:3, :3], t[:3, 3]
    if prim.kind == "box":
        ext = np.abs(r) @ prim.size
    elif prim.kind in ("cylinder", "capsule"):
        rad, half = prim.size
        a = r[:, 2]
        ext = np.abs(a) * half
        ext = ext + (rad if prim.kind == "capsule" else rad * np.sqrt(np.clip(1 - a * a, 0, 1)))
    elif prim.kind == "sphere":
        ext = np.full(3, prim.size[0])
    else:
        assert prim.mesh is not None, "Primitive checks that a mesh primitive has its mesh"
        v = prim.mesh.vertices @ r.T + c
        return np.stack([v.min(0), v.max(0)])
    return np.stack([c - ext, c + ext])
