"""The one interface of every articulated object, procedural or imported.

Canonical object frame: z up; the object stands on z = 0 (its bottom); +x points toward the user,
the object's "front" (where a hand approaches the handle or lid edge); the origin is at the centre
of the base footprint. Part frames are placed by :class:`~haoi_envs.objects.part.Part` relative to
their parents at q = 0 and moved by their joints (:class:`KinematicTree`).

Joint convention: q = 0 is closed, each joint's range is ``(0, q_max)`` and its axis sign makes
increasing q open. ``q`` arguments are ``(J,)`` arrays (``None`` means closed, all zeros).

Signed distances are NEGATIVE inside the object and positive outside, in metres (``trimesh``'s
``proximity.signed_distance`` uses the opposite sign).

Geometry is lazy: constructing an object only stores its specs; meshes, mass properties, SDF
evaluators and base point clouds are built on first use and cached on the instance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from haoi_envs.mjcf import OBJECT_PREFIX, MjcfFragment
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.kinematic_tree import KinematicTree
from haoi_envs.objects.mass_properties import PartMassProperties, mesh_mass_properties
from haoi_envs.objects.object_summary import describe_object
from haoi_envs.objects.part import Part
from haoi_envs.objects.point_cloud import PointCloud
from haoi_envs.objects.primitive_mesh import part_mesh, primitive_bounds
from haoi_envs.objects.signed_distance import SignedDistanceMixin
from haoi_envs.objects.surface_sampling import POINT_CLOUD_CACHE_SIZE as POINT_CLOUD_CACHE_SIZE
from haoi_envs.objects.surface_sampling import BaseClouds, sample_surface

if TYPE_CHECKING:
    import mujoco
    import torch
    import trimesh

    from haoi_envs.objects.part_sdf import PartSdf
    from haoi_envs.scene import SceneElement


def _index(what: str, key: str | int, names: list[str]) -> int:
    """The index of ``key``, a name in ``names`` or an index into them (``what``: ``"part"`` or
    ``"joint"``, for the error).

    Raises:
        InvalidChoiceError: no such name or index.
    """
    if isinstance(key, int | np.integer) and not isinstance(key, bool):
        if 0 <= int(key) < len(names):
            return int(key)
        raise InvalidChoiceError(f"{what} index", key, list(range(len(names))))
    if key not in names:
        raise InvalidChoiceError(what, key, names)
    return names.index(key)


class ArticulatedObject(SignedDistanceMixin):
    """An articulated object: parts in a kinematic tree, joints, and graspable regions.

    Args:
        category: object category (``constants.CATEGORIES`` or e.g. ``"custom"`` for imports).
        instance: instance index, or ``None`` for a fresh random or imported object.
        variant: structural variant (e.g. ``"door"`` / ``"drawer"``; ``"default"``).
        name: unique readable name, e.g. ``"laptop_03_default"``.
        parts: the parts, parents before children; part 0 is the fixed base.
        joints: the joints, each moving one non-base part.
        grasp_regions: graspable regions (at least one per movable part for procedural objects).
        meta: free-form provenance (generator parameters, source file), kept out of equality.
    """

    def __init__(
        self,
        category: str,
        instance: int | None,
        variant: str,
        name: str,
        parts: tuple[Part, ...],
        joints: tuple[JointSpec, ...],
        grasp_regions: tuple[GraspRegion, ...],
        meta: dict[str, Any] | None = None,
    ):
        self._category, self._instance, self._variant, self._name = (
            category,
            instance,
            variant,
            name,
        )
        self._parts = tuple(parts)
        self._joints = tuple(joints)
        self._regions = tuple(grasp_regions)
        self.meta: dict[str, Any] = dict(meta or {})
        self._tree = KinematicTree(self._parts, self._joints)
        if not self._joints:
            raise InvalidArgumentError(f"object {name!r} has no joints")
        names = self.part_names
        rnames = [r.name for r in self._regions]
        if len(set(rnames)) != len(rnames):
            raise InvalidArgumentError(f"grasp region names must be unique, got {rnames}")
        for r in self._regions:
            if r.part not in names:
                raise InvalidChoiceError(f"part of grasp region {r.name!r}", r.part, names)
        self._part_meshes: tuple[trimesh.Trimesh, ...] | None = None
        self._mass: tuple[PartMassProperties, ...] | None = None
        self._sdf: PartSdf | None = None
        self._clouds = BaseClouds()

    # ------------------------------------------------------------------ identity and specs
    @property
    def category(self) -> str:
        """Object category."""
        return self._category

    @property
    def instance(self) -> int | None:
        """Instance index in its category, or ``None`` (fresh random or imported)."""
        return self._instance

    @property
    def variant(self) -> str:
        """Structural variant."""
        return self._variant

    @property
    def name(self) -> str:
        """Readable unique name."""
        return self._name

    @property
    def parts(self) -> tuple[Part, ...]:
        """The parts; part 0 is the fixed base."""
        return self._parts

    @property
    def joints(self) -> tuple[JointSpec, ...]:
        """The joints, in the order of ``q``."""
        return self._joints

    @property
    def grasp_regions(self) -> tuple[GraspRegion, ...]:
        """The graspable regions."""
        return self._regions

    @property
    def part_names(self) -> list[str]:
        """Part names in part order."""
        return [p.name for p in self._parts]

    @property
    def num_parts(self) -> int:
        """Number of parts P."""
        return len(self._parts)

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return len(self._joints)

    @property
    def joint_type(self) -> str:
        """``"revolute"`` or ``"prismatic"`` (``"mixed"`` only for imported mixed objects)."""
        types = {j.type for j in self._joints}
        return types.pop() if len(types) == 1 else "mixed"

    @property
    def joint_ranges(self) -> np.ndarray:
        """``(J, 2)`` joint ranges ``(0, q_max)``, rad or m."""
        return np.array([j.range for j in self._joints], dtype=np.float64).reshape(-1, 2)

    def part_index(self, part: str | int) -> int:
        """Index of a part given by name or index.

        Raises:
            InvalidChoiceError: no such part.
        """
        return _index("part", part, self.part_names)

    def joint_index(self, joint: str | int) -> int:
        """Index of a joint given by name or index.

        Raises:
            InvalidChoiceError: no such joint.
        """
        return _index("joint", joint, [j.name for j in self._joints])

    def check_q(self, q: ArrayLike | None) -> np.ndarray:
        """``q`` as a float array ``(J,)`` (zeros when ``None``).

        Raises:
            InvalidArgumentError: wrong shape.
        """
        q = self._tree.check_q(q)
        if q.ndim != 1:
            raise InvalidArgumentError(f"joint state must have shape ({self.num_joints},)")
        return q

    # ------------------------------------------------------------------ kinematics
    def part_poses(self, q: ArrayLike | None = None) -> np.ndarray:
        """Poses of all parts in the object frame.

        Args:
            q: ``(..., J)`` joint values (batched states allowed), or ``None`` for closed.

        Returns:
            ``(..., P, 4, 4)`` poses.
        """
        return self._tree.poses(q)

    def part_poses_torch(self, q: torch.Tensor) -> torch.Tensor:
        """Differentiable part poses: ``(..., J)`` tensor -> ``(..., P, 4, 4)``."""
        return self._tree.poses_torch(q)

    def part_pose(self, part: str | int, q: ArrayLike | None = None) -> np.ndarray:
        """``(4, 4)`` pose of one part (name or index) in the object frame at ``q (J,)``."""
        return self.part_poses(self.check_q(q))[self.part_index(part)]

    def joint_axis_world(self, j: int | str, q: ArrayLike | None = None) -> np.ndarray:
        """``(3,)`` unit axis of joint ``j`` in the object frame at ``q``."""
        spec = self._joints[self.joint_index(j)]
        return self.part_pose(spec.part, q)[:3, :3] @ spec.axis

    def joint_origin_world(self, j: int | str, q: ArrayLike | None = None) -> np.ndarray:
        """``(3,)`` point on joint ``j``'s axis (its ``pos``), object frame at ``q``, metres."""
        spec = self._joints[self.joint_index(j)]
        t = self.part_pose(spec.part, q)
        return t[:3, :3] @ spec.pos + t[:3, 3]

    # ------------------------------------------------------------------ meshes
    def part_meshes(self) -> tuple[trimesh.Trimesh, ...]:
        """Watertight mesh of each part in its part frame (union of its primitives; cached).

        The returned meshes are shared: copy before modifying.
        """
        if self._part_meshes is None:
            self._part_meshes = tuple(part_mesh(p.primitives) for p in self._parts)
        return self._part_meshes

    def meshes(self, q: ArrayLike | None = None) -> tuple[trimesh.Trimesh, ...]:
        """Part meshes placed in the object frame at ``q`` (new copies)."""
        poses = self.part_poses(self.check_q(q))
        out = []
        for m, t in zip(self.part_meshes(), poses, strict=True):
            c = m.copy()
            c.apply_transform(t)
            out.append(c)
        return tuple(out)

    def mesh(self, q: ArrayLike | None = None) -> trimesh.Trimesh:
        """All parts' meshes at ``q`` concatenated into one mesh, object frame."""
        import trimesh

        # trimesh annotates concatenate() as any Geometry; Trimeshes in, a Trimesh out
        return cast("trimesh.Trimesh", trimesh.util.concatenate(list(self.meshes(q))))

    # ------------------------------------------------------------------ signed distance
    # (SignedDistanceMixin: part_signed_distances, signed_distance, nearest_part and
    # signed_distance_torch)

    # ------------------------------------------------------------------ point clouds
    def sample_point_cloud(
        self, n: int = 2048, q: ArrayLike | None = None, seed: int = 0
    ) -> PointCloud:
        """Surface points, area-weighted over all parts, at joint state ``q``.

        Points are sampled once per ``(n, seed)`` in the part frames (cached), then moved by the
        part poses at ``q``, so a new joint state costs one transform.

        Args:
            n: number of points N.
            q: ``(J,)`` joint state (``None``: closed).
            seed: sampling seed.

        Returns:
            A :class:`PointCloud` in the object frame.
        """
        if int(n) < 1:
            raise InvalidArgumentError(f"n must be a positive integer, got {n}")
        n, seed = int(n), int(seed)
        base = self._clouds.get(
            n,
            seed,
            lambda: sample_surface(self.part_meshes(), self.part_names, self._regions, n, seed),
        )
        poses = self.part_poses(self.check_q(q))[base.part_id]  # (N, 4, 4)
        rot = poses[:, :3, :3]
        pts = np.einsum("nij,nj->ni", rot, base.points) + poses[:, :3, 3]
        nrm = np.einsum("nij,nj->ni", rot, base.normals)
        return PointCloud(pts, nrm, base.part_id.copy(), base.graspable.copy())

    # ------------------------------------------------------------------ mass
    def mass_properties(self) -> tuple[PartMassProperties, ...]:
        """Mass, centre of mass (part frame) and inertia (about the CoM) of each part (cached)."""
        if self._mass is None:
            self._mass = tuple(
                mesh_mass_properties(m, p.mass, p.density)
                for m, p in zip(self.part_meshes(), self._parts, strict=True)
            )
        return self._mass

    @property
    def total_mass(self) -> float:
        """Sum of the part masses, kg."""
        return float(sum(m.mass for m in self.mass_properties()))

    def center_of_mass(self, q: ArrayLike | None = None) -> np.ndarray:
        """``(3,)`` centre of mass of the whole object in the object frame at ``q``, metres."""
        poses = self.part_poses(self.check_q(q))
        mp = self.mass_properties()
        m = np.array([p.mass for p in mp])
        com = np.stack([t[:3, :3] @ p.com + t[:3, 3] for p, t in zip(mp, poses, strict=True)])
        return (m[:, None] * com).sum(0) / m.sum()

    # ------------------------------------------------------------------ extent
    def bounds(self, q: ArrayLike | None = None) -> np.ndarray:
        """``(2, 3)`` axis-aligned bounds (min, max) at ``q``, object frame, metres."""
        poses = self.part_poses(self.check_q(q))
        b = np.stack(
            [
                primitive_bounds(prim, poses[i])
                for i, part in enumerate(self._parts)
                for prim in part.primitives
            ]
        )
        return np.stack([b[:, 0].min(0), b[:, 1].max(0)])

    @property
    def size_m(self) -> np.ndarray:
        """``(3,)`` closed-state extent along x, y, z, metres."""
        b = self.bounds()
        return b[1] - b[0]

    # ------------------------------------------------------------------ export
    def to_mjcf(self, prefix: str = OBJECT_PREFIX) -> MjcfFragment:
        """The object as an MJCF fragment (see :mod:`haoi_envs.objects.mjcf_export`)."""
        from haoi_envs.objects.mjcf_export import object_mjcf

        return object_mjcf(self, prefix)

    def to_spec(self) -> mujoco.MjSpec:
        """The object as a ``mujoco.MjSpec`` without a name prefix
        (:func:`~haoi_envs.objects.mjcf_export.object_spec`)."""
        from haoi_envs.objects.mjcf_export import object_spec

        return object_spec(self)

    def to_element(self, prefix: str = OBJECT_PREFIX) -> SceneElement:
        """The object as a scene element: its spec, attached under ``prefix``."""
        from haoi_envs.scene import SceneElement

        return SceneElement(self.to_spec(), prefix)

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly summary: identity, size, joints (world axis/origin at q = 0), masses,
        graspable regions (object-frame centre and approach at q = 0); see
        :func:`~haoi_envs.objects.object_summary.describe_object`."""
        return describe_object(self)

    def __repr__(self) -> str:
        return (
            f"ArticulatedObject({self._name!r}, category={self._category!r}, "
            f"instance={self._instance}, variant={self._variant!r}, parts={self.part_names}, "
            f"joints={[j.name for j in self._joints]})"
        )
