"""One geometric primitive of an object part."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from haoi_envs.errors import InvalidArgumentError, check_choice
from haoi_envs.objects._arrays import frozen_quat, frozen_vector
from haoi_envs.objects.transforms import IDENTITY_QUAT, pose_matrix

if TYPE_CHECKING:
    import trimesh

PRIMITIVE_KINDS: tuple[str, ...] = ("box", "cylinder", "capsule", "sphere", "mesh")
"""Primitive kinds. ``sphere`` is an addition to the four of the interface (URDF spheres)."""

SIZE_LENGTHS: dict[str, int] = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "mesh": 3}
"""Number of entries of ``Primitive.size`` per kind."""


@dataclass(frozen=True, eq=False)
class Primitive:
    """A box, cylinder, capsule, sphere or mesh placed in its part's frame.

    Sizes follow MuJoCo: ``box`` half extents ``(hx, hy, hz)``; ``cylinder`` and ``capsule``
    ``(radius, half_length)`` along the primitive's local z (a capsule's half length excludes its
    hemispherical caps); ``sphere`` ``(radius,)``; ``mesh`` the scale ``(sx, sy, sz)`` applied to
    the file's vertices. All in metres.

    Attributes:
        kind: one of :data:`PRIMITIVE_KINDS`.
        size: see above.
        pos: ``(3,)`` primitive origin in the part frame, metres.
        quat_wxyz: ``(4,)`` primitive orientation in the part frame.
        mesh_file: absolute path of the mesh file (``kind == "mesh"``), used for MJCF assets.
        mesh: the loaded mesh in the primitive frame with ``size`` (the scale) already applied
            (``kind == "mesh"``).
        rgba: colour overriding the part's (e.g. a lens, a display, a metal handle), or None.
    """

    kind: str
    size: np.ndarray
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat_wxyz: np.ndarray = field(default_factory=lambda: np.array(IDENTITY_QUAT))
    mesh_file: str | None = None
    mesh: trimesh.Trimesh | None = None
    rgba: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        check_choice("primitive kind", self.kind, PRIMITIVE_KINDS)
        size = frozen_vector(self.size, SIZE_LENGTHS[self.kind], f"{self.kind} size")
        if np.any(size <= 0) and self.kind != "capsule":
            raise InvalidArgumentError(f"{self.kind} size must be positive, got {size.tolist()}")
        if self.kind == "capsule" and (size[0] <= 0 or size[1] < 0):
            raise InvalidArgumentError(f"capsule size must be (r > 0, h >= 0), got {size.tolist()}")
        if self.kind == "mesh" and self.mesh is None:
            raise InvalidArgumentError("a mesh primitive needs its loaded mesh")
        if self.rgba is not None:
            object.__setattr__(self, "rgba", tuple(float(c) for c in self.rgba))
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pos", frozen_vector(self.pos, 3, "primitive pos"))
        object.__setattr__(self, "quat_wxyz", frozen_quat(self.quat_wxyz, "primitive quat"))

    @property
    def pose(self) -> np.ndarray:
        """``(4, 4)`` pose of the primitive in its part frame."""
        return pose_matrix(self.pos, self.quat_wxyz)


def box(half_extents: ArrayLike, pos: ArrayLike = (0, 0, 0), quat: ArrayLike = IDENTITY_QUAT):
    """A box primitive of half extents ``(3,)`` metres at ``pos`` in the part frame."""
    return Primitive("box", np.asarray(half_extents), np.asarray(pos), np.asarray(quat))


def cylinder(
    radius: float, half_length: float, pos: ArrayLike = (0, 0, 0), quat: ArrayLike = IDENTITY_QUAT
) -> Primitive:
    """A cylinder primitive along its local z."""
    return Primitive("cylinder", np.array([radius, half_length]), np.asarray(pos), np.asarray(quat))


def capsule(
    radius: float, half_length: float, pos: ArrayLike = (0, 0, 0), quat: ArrayLike = IDENTITY_QUAT
) -> Primitive:
    """A capsule primitive along its local z (``half_length`` excludes the caps)."""
    return Primitive("capsule", np.array([radius, half_length]), np.asarray(pos), np.asarray(quat))


def recoloured(prim: Primitive, rgba: tuple[float, float, float, float]) -> Primitive:
    """A copy of ``prim`` with its own colour."""
    from dataclasses import replace

    r, g, b, a = rgba  # any 4-sequence, stored as a tuple
    return replace(prim, rgba=(r, g, b, a))
