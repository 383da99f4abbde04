"""Rules for the joint damping, dry friction and armature of the objects.

From ``shared/notes/contact-physics.md``: with hinge frictionloss around 0.1 N m a laptop lid falls
after release, at 0.8-1.5 N m it stays where left, and frictionloss needs the notes'
solreffriction/solimpfriction (see :mod:`haoi_envs.objects.joint_spec`) to stop creep. Lids
loaded by gravity get ``HOLD_FACTOR`` times their worst-case gravity torque ``m g d`` (d: the
CoM's distance from the hinge), so they stay at any angle with margin; drawers and racks get a
slide friction of ``SLIDE_FRICTION_COEFF m g`` (rollers and slides, they stay where left).
"""

from __future__ import annotations

GRAVITY = 9.81
"""m/s^2."""

HOLD_FACTOR = 1.8
"""Hinge frictionloss over the worst-case gravity torque of a gravity-loaded lid or arm."""

SLIDE_FRICTION_COEFF = 0.1
"""Prismatic frictionloss over the part's weight."""

ARMATURE_FRACTION = 0.1
"""Joint armature as a fraction of the part's inertia about (or mass along) the joint."""


def hold_friction(mass: float, lever: float, floor: float = 0.0, factor: float = HOLD_FACTOR):
    """Hinge frictionloss (N m) that holds a part of ``mass`` kg whose CoM is ``lever`` metres
    from a horizontal hinge axis at any angle: ``max(floor, factor m g lever)``."""
    return max(floor, factor * mass * GRAVITY * lever)


def slide_friction(mass: float, floor: float = 1.0) -> float:
    """Prismatic frictionloss (N) of a drawer or rack of ``mass`` kg."""
    return max(floor, SLIDE_FRICTION_COEFF * mass * GRAVITY)


def hinge_armature(mass: float, lever: float, floor: float = 1e-5) -> float:
    """Armature (kg m^2): a fraction of the inertia ``m lever^2`` about the hinge."""
    return max(floor, ARMATURE_FRACTION * mass * lever * lever)


def slide_armature(mass: float, floor: float = 1e-3) -> float:
    """Armature (kg) of a slide joint moving ``mass`` kg."""
    return max(floor, ARMATURE_FRACTION * mass)
