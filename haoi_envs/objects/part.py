"""One rigid part of an articulated object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects._arrays import frozen_quat, frozen_vector
from haoi_envs.objects.primitive import Primitive
from haoi_envs.objects.transforms import IDENTITY_QUAT, pose_matrix

DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True, eq=False)
class Part:
    """A rigid part: its place in the kinematic tree, its geometry and its mass.

    Attributes:
        name: unique within the object (e.g. ``"screen"``); MJCF bodies are named after it.
        parent: name of the parent part; ``None`` only for part 0, the fixed base.
        pos: ``(3,)`` part-frame origin in the parent part frame at q = 0, metres (for the base:
            in the object frame).
        quat_wxyz: ``(4,)`` part-frame orientation in the parent part frame at q = 0.
        primitives: the part's geometry, each in the part frame.
        rgba: colour, 4 floats in [0, 1].
        mass: part mass, kg; exactly one of ``mass`` and ``density`` is given.
        density: material density, kg/m^3 (the mass then follows from the mesh volume).
        noun: friendly noun for captions ("screen", "lid", "arm", "blade", "door", "drawer",
            "rack", "temple", "base", "body", "frame").
    """

    name: str
    parent: str | None
    pos: np.ndarray
    quat_wxyz: np.ndarray
    primitives: tuple[Primitive, ...]
    rgba: tuple[float, float, float, float] = DEFAULT_RGBA
    mass: float | None = None
    density: float | None = None
    noun: str = "body"

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos", frozen_vector(self.pos, 3, f"part {self.name!r} pos"))
        object.__setattr__(
            self, "quat_wxyz", frozen_quat(self.quat_wxyz, f"part {self.name!r} quat")
        )
        object.__setattr__(self, "primitives", tuple(self.primitives))
        object.__setattr__(self, "rgba", tuple(float(c) for c in self.rgba))
        if not self.primitives:
            raise InvalidArgumentError(f"part {self.name!r} has no primitives")
        if (self.mass is None) == (self.density is None):
            raise InvalidArgumentError(
                f"part {self.name!r}: give exactly one of mass and density "
                f"(got mass={self.mass}, density={self.density})"
            )
        for v, what in ((self.mass, "mass"), (self.density, "density")):
            if v is not None and not v > 0:
                raise InvalidArgumentError(f"part {self.name!r}: {what} must be positive, got {v}")
        if len(self.rgba) != 4:
            raise InvalidArgumentError(f"part {self.name!r}: rgba needs 4 values, got {self.rgba}")

    @property
    def rest_pose(self) -> np.ndarray:
        """``(4, 4)`` pose of the part frame in its parent's frame at q = 0."""
        return pose_matrix(self.pos, self.quat_wxyz)


def make_part(
    name: str,
    parent: str | None,
    primitives,
    *,
    pos=(0.0, 0.0, 0.0),
    quat=IDENTITY_QUAT,
    rgba=DEFAULT_RGBA,
    mass: float | None = None,
    density: float | None = None,
    noun: str = "body",
) -> Part:
    """Keyword-friendly :class:`Part` constructor."""
    return Part(
        name,
        parent,
        np.asarray(pos),
        np.asarray(quat),
        tuple(primitives),
        rgba,
        mass,
        density,
        noun,
    )
