"""One joint of an articulated object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haoi_envs.constants import JOINT_TYPES
from haoi_envs.errors import InvalidArgumentError, check_choice
from haoi_envs.objects._arrays import frozen_unit, frozen_vector

SOLREF_FRICTION = (0.002, 1.0)
"""Joint ``solreffriction`` (contact-physics notes: without it a joint creeps under its
frictionloss)."""

SOLIMP_FRICTION = (0.99, 0.9999, 0.001)
"""Joint ``solimpfriction`` (contact-physics notes)."""


@dataclass(frozen=True, eq=False)
class JointSpec:
    """A 1-DoF joint that moves one child part relative to its parent.

    Convention: q = 0 is closed, ``range = (0, q_max)`` and the axis sign is chosen so that
    increasing q opens. The joint transform at q is applied in the child part frame after its
    rest pose: revolute ``T(pos) R(axis, q) T(-pos)``, prismatic ``T(q axis)`` (MuJoCo's hinge
    and slide semantics).

    Attributes:
        name: unique within the object; MJCF joints are named after it.
        type: ``"revolute"`` (radians) or ``"prismatic"`` (metres).
        part: name of the child part it moves.
        axis: ``(3,)`` unit axis in the child part frame.
        pos: ``(3,)`` a point on the axis in the child part frame, metres.
        range: ``(0, q_max)``, radians or metres.
        damping: viscous damping, N m s/rad or N s/m.
        frictionloss: dry friction, N m or N (holds the part where it was left).
        armature: rotor inertia added to the joint, kg m^2 or kg.
        stiffness: spring stiffness toward ``springref``, N m/rad or N/m (0: none).
        springref: spring rest position, rad or m.
    """

    name: str
    type: str
    part: str
    axis: np.ndarray
    pos: np.ndarray
    range: tuple[float, float]
    damping: float = 0.1
    frictionloss: float = 0.0
    armature: float = 0.0
    stiffness: float = 0.0
    springref: float = 0.0

    def __post_init__(self) -> None:
        check_choice("joint type", self.type, JOINT_TYPES)
        object.__setattr__(self, "axis", frozen_unit(self.axis, f"joint {self.name!r} axis"))
        object.__setattr__(self, "pos", frozen_vector(self.pos, 3, f"joint {self.name!r} pos"))
        lo, hi = (float(v) for v in self.range)
        if lo != 0.0 or not hi > 0.0:
            raise InvalidArgumentError(
                f"joint {self.name!r}: range must be (0, q_max > 0) (q = 0 is closed), "
                f"got {self.range}"
            )
        object.__setattr__(self, "range", (lo, hi))
        for what in ("damping", "frictionloss", "armature", "stiffness"):
            if getattr(self, what) < 0:
                raise InvalidArgumentError(f"joint {self.name!r}: {what} must be >= 0")

    @property
    def q_max(self) -> float:
        """Fully open joint value, rad or m."""
        return self.range[1]
