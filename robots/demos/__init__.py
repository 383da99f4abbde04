"""Demonstrations for imitation learning: dataset sequences retargeted to the ShadowHand and
tracked in its environment, kept when the object followed, stored as Minari datasets
(layout: :mod:`haoi_envs.demo_format`)."""

from robots.demos.builder import BuildSummary, build_demos, track_refined, track_sequence
from robots.demos.config import DemoBuildConfig
from robots.demos.expert import reference_targets

__all__ = [
    "BuildSummary",
    "DemoBuildConfig",
    "build_demos",
    "reference_targets",
    "track_refined",
    "track_sequence",
]
