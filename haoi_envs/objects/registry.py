"""The procedural object registry: categories, variants and deterministic instances.

Instance ``i`` of a category is generated from a seed derived from the category name and ``i``
(``SeedSequence([crc32(category), 0, i])``), so it is the same on every machine and run; a
``seed`` instead of an instance gives a fresh random instance (``SeedSequence([crc32(category),
1, seed])``, ``instance`` None). The variant (cabinet ``door``/``drawer``, dishwasher
``door``/``rack``; ``default`` elsewhere) changes the structure, not the sampled sizes; by default
it follows the parity of the instance (or seed): even -> the revolute variant.
"""

from __future__ import annotations

import zlib
from functools import lru_cache

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError, check_choice
from haoi_envs.objects.articulated_object import ArticulatedObject
from haoi_envs.objects.generators import GENERATORS
from haoi_envs.objects.generators.object_generator import ParamSampler, recentre

INSTANCES_PER_CATEGORY = 40
"""Deterministic instances per category (``instance`` in ``range(INSTANCES_PER_CATEGORY)``)."""

OBJECT_CACHE_SIZE = 128
"""Deterministic instances kept in memory (with their lazily built meshes)."""


def list_categories() -> tuple[str, ...]:
    """The procedural categories (``constants.CATEGORIES``)."""
    return CATEGORIES


def variants(category: str) -> tuple[str, ...]:
    """Variants of a category; the first is the revolute one.

    Raises:
        InvalidChoiceError: unknown category.
    """
    check_choice("category", category, CATEGORIES)
    return GENERATORS[category].variants


def instance_seed(category: str, instance: int | None, seed: int | None = None):
    """The ``SeedSequence`` of an instance (or of a fresh ``seed``)."""
    key = zlib.crc32(category.encode())
    if seed is not None:
        return np.random.SeedSequence([key, 1, int(seed)])
    if instance is None:
        raise InvalidArgumentError("instance_seed needs an instance or a seed")
    return np.random.SeedSequence([key, 0, int(instance)])


def make_object(
    category: str, instance: int | None = 0, variant: str | None = None, seed: int | None = None
) -> ArticulatedObject:
    """Builds (or returns the cached) procedural object.

    Construction is cheap: meshes, mass properties and point clouds are built on first use.

    Args:
        category: one of :func:`list_categories`.
        instance: instance index in ``range(INSTANCES_PER_CATEGORY)``; ignored (use ``None``)
            when ``seed`` is given.
        variant: one of :func:`variants` ``(category)``; default by parity (even: revolute).
        seed: when given, a fresh random instance drawn from this seed (``instance`` None).

    Raises:
        InvalidChoiceError: unknown category, instance or variant (lists the valid values).
        InvalidArgumentError: neither an instance nor a seed.
    """
    check_choice("category", category, CATEGORIES)
    gen = GENERATORS[category]
    if variant is not None:
        check_choice(f"variant of {category}", variant, gen.variants)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise InvalidArgumentError(f"seed must be an integer, got {seed!r}")
        return _build(category, None, variant or gen.default_variant(int(seed)), int(seed))
    if instance is None:
        raise InvalidArgumentError("give an instance index or a seed (both are None)")
    valid = list(range(INSTANCES_PER_CATEGORY))
    if isinstance(instance, bool) or not isinstance(instance, int | np.integer):
        raise InvalidChoiceError("instance", instance, valid)
    check_choice("instance", int(instance), valid)
    return _cached(category, int(instance), variant or gen.default_variant(int(instance)))


@lru_cache(maxsize=OBJECT_CACHE_SIZE)
def _cached(category: str, instance: int, variant: str) -> ArticulatedObject:
    return _build(category, instance, variant, None)


def _build(category: str, instance: int | None, variant: str, seed: int | None):
    gen = GENERATORS[category]
    rng = np.random.default_rng(instance_seed(category, instance, seed))
    spec = gen.build(ParamSampler(rng), variant)
    tag = f"{instance:02d}" if instance is not None else f"s{seed}"
    name = f"{category}_{tag}" if len(gen.variants) == 1 else f"{category}_{tag}_{variant}"
    meta = {"generator": category, "seed": seed, "params": dict(spec.params)}
    return ArticulatedObject(
        category,
        instance,
        variant,
        name,
        recentre(spec.parts),
        spec.joints,
        spec.grasp_regions,
        meta,
    )
