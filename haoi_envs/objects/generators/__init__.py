"""Procedural generators, one module per category (sampled ranges in each module docstring)."""

from __future__ import annotations

from haoi_envs.objects.generators import (
    box,
    cabinet,
    dishwasher,
    eyeglasses,
    laptop,
    scissors,
    stapler,
)
from haoi_envs.objects.generators.object_generator import ObjectGenerator

GENERATORS: dict[str, ObjectGenerator] = {
    m.GENERATOR.category: m.GENERATOR
    for m in (laptop, box, stapler, scissors, cabinet, dishwasher, eyeglasses)
}
"""Generator of each category, in ``constants.CATEGORIES`` order."""
