"""The description of one procedural category generator and the shared build steps."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import Part
from haoi_envs.objects.primitive_mesh import primitive_bounds


class ParamSampler:
    """Draws named parameters from an rng and records them (for ``ArticulatedObject.meta``).

    Args:
        rng: the instance's random generator.
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.params: dict[str, float | str] = {}

    def uniform(self, name: str, lo: float, hi: float) -> float:
        """A uniform draw in ``[lo, hi]``, recorded under ``name``."""
        v = float(self.rng.uniform(lo, hi))
        self.params[name] = v
        return v

    def choice(self, name: str, options):
        """A uniform choice among ``options``, recorded under ``name``."""
        v = options[int(self.rng.integers(len(options)))]
        self.params[name] = v
        return v


@dataclass(frozen=True)
class GeneratedObject:
    """What a category builder returns: the specs of one instance."""

    parts: tuple[Part, ...]
    joints: tuple[JointSpec, ...]
    grasp_regions: tuple[GraspRegion, ...]
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ObjectGenerator:
    """One procedural category.

    Attributes:
        category: category name.
        variants: structural variants; the first is the revolute one (even instances).
        build: ``build(sampler, variant) -> GeneratedObject``.
        size_bounds_m: ``((x, y, z) min, (x, y, z) max)`` closed-state size of every instance,
            metres (documented in the category module).
        mass_range_kg: total mass range of every instance, kg.
    """

    category: str
    variants: tuple[str, ...]
    build: Callable[[ParamSampler, str], GeneratedObject]
    size_bounds_m: tuple[tuple[float, float, float], tuple[float, float, float]]
    mass_range_kg: tuple[float, float]

    def default_variant(self, index: int) -> str:
        """Variant by parity: even -> the first (revolute) variant, odd -> the second."""
        return (
            self.variants[index % len(self.variants)]
            if len(self.variants) > 1
            else self.variants[0]
        )


def recentre(parts: tuple[Part, ...]) -> tuple[Part, ...]:
    """Shifts the base so the closed object's footprint is centred on the origin and its bottom
    is at z = 0 (the canonical object frame)."""
    from haoi_envs.objects.kinematic_tree import KinematicTree

    poses = KinematicTree(parts, ()).poses(np.zeros(0))
    b = np.stack(
        [primitive_bounds(pr, poses[i]) for i, p in enumerate(parts) for pr in p.primitives]
    )
    lo, hi = b[:, 0].min(0), b[:, 1].max(0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    base = replace(parts[0], pos=np.asarray(parts[0].pos) + shift)
    return (base, *parts[1:])
