"""Which object an environment manipulates: a category's procedural instance, or an imported
file or :class:`~haoi_envs.objects.ArticulatedObject`, checked from the ``gym.make`` keywords."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.errors import InvalidArgumentError, check_choice

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject


@dataclass(frozen=True)
class EnvObject:
    """The object keywords of an environment, checked.

    Attributes:
        category: the category (an imported object's own, possibly ``None``).
        instance: the instance index, or ``None`` (a new random instance at every reset, or an
            imported object).
        variant: the variant (cabinet ``door``/``drawer``, dishwasher ``door``/``rack``), or
            ``None``.
        imported: the imported object, or ``None``.
    """

    category: str | None
    instance: int | None
    variant: str | None
    imported: ArticulatedObject | None

    @classmethod
    def of(cls, category, instance, variant, obj, graspable) -> EnvObject:
        """Checks ``category``/``instance``/``variant`` or ``object``/``graspable``.

        Raises:
            InvalidArgumentError: both or neither given, a path that is neither, ``graspable``
                for an ``ArticulatedObject``.
            InvalidChoiceError: an unknown category, instance or variant.
        """
        from haoi_envs.objects import INSTANCES_PER_CATEGORY, variants

        if obj is not None:
            imported = imported_object(obj, category, variant, graspable)
            return cls(imported.category, None, None, imported)
        if category is None:
            raise InvalidArgumentError(
                "no object: pass object= (a URDF or MJCF path, or an ArticulatedObject) to an "
                "Articulated-<Hand>-v0 id, or category= (one of "
                f"{', '.join(map(repr, CATEGORIES))})"
            )
        check_choice("category", category, CATEGORIES)
        if instance is not None:
            check_choice("instance", instance, list(range(INSTANCES_PER_CATEGORY)))
        if variant is not None:
            check_choice(f"variant of {category}", variant, variants(category))
        return cls(category, instance, variant, None)

    def make(self, rng: np.random.Generator | None) -> ArticulatedObject:
        """The object: the imported one, the instance, or (``instance=None``) a new random
        instance drawn from ``rng`` (of the first variant when none is named)."""
        from haoi_envs.objects import make_object, variants

        if self.imported is not None:
            return self.imported
        assert self.category is not None, "of() requires a category without an object"
        if self.instance is not None:
            return make_object(self.category, self.instance, variant=self.variant)
        seed = int((rng or np.random.default_rng(0)).integers(2**31))
        variant = self.variant if self.variant is not None else variants(self.category)[0]
        return make_object(self.category, instance=None, variant=variant, seed=seed)


def imported_object(obj, category, variant, graspable) -> ArticulatedObject:
    """The ``object=`` argument as an :class:`ArticulatedObject` (loading a file).

    Raises:
        InvalidArgumentError: ``category`` or ``variant`` given too, ``graspable`` for an
            ``ArticulatedObject``, or neither a path nor an object.
    """
    from haoi_envs.objects import ArticulatedObject, load_object

    if category is not None or variant is not None:
        given, value = ("category", category) if category is not None else ("variant", variant)
        raise InvalidArgumentError(
            f"{given}={value!r} and object= both "
            "given: an imported object has no category or variant; use an "
            "Articulated-<Hand>-v0 id (e.g. haoi_envs/Articulated-MANO-v0) for object=, or "
            "pass category=None"
        )
    if isinstance(obj, ArticulatedObject):
        if graspable is not None:
            raise InvalidArgumentError(
                "graspable= applies to an object file; an ArticulatedObject has its regions"
            )
        return obj
    if not isinstance(obj, str | os.PathLike):
        raise InvalidArgumentError(
            "object must be a path to a URDF or MJCF file or an ArticulatedObject, got "
            f"{type(obj).__name__}"
        )
    return load_object(obj, graspable)


def check_graspable(obj: ArticulatedObject) -> None:
    """Checks that an object has a grasp region for the hand to start at.

    Raises:
        InvalidArgumentError: the object has no grasp region.
    """
    if not obj.grasp_regions:
        raise InvalidArgumentError(
            f"object {obj.name!r} has no grasp region, so the hand has nowhere to start; "
            "import it with graspable= names or None (one region per moving part)"
        )


def start_regions(obj: ArticulatedObject, joint: int) -> tuple[list[int], int]:
    """Where the hand may start on an object for a task that moves one joint.

    Args:
        obj: the object (with a grasp region, :func:`check_graspable`).
        joint: index of the moved joint (checked).

    Returns:
        ``(regions, moved_part)``: the indices of the grasp regions on the part the joint moves
        (all the object's regions when none is on it), and that part's index.
    """
    moved = obj.joints[joint].part
    regions = [k for k, r in enumerate(obj.grasp_regions) if r.part == moved]
    return regions or list(range(len(obj.grasp_regions))), [p.name for p in obj.parts].index(moved)
