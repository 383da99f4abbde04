"""Imitation learning of ShadowHand controllers from haoi demonstrations (BC, DAgger) on
stable-baselines3 policies; reads the Minari layout of :mod:`haoi_envs.demo_format`."""

from policies.imitation.checkpoint import load_policy, save_policy
from policies.imitation.config import ALGOS, ImitationConfig
from policies.imitation.errors import ImitationError
from policies.imitation.evaluate import CategoryResult, evaluate, wilson
from policies.imitation.trainer import TrainSummary, train

__all__ = [
    "ALGOS",
    "CategoryResult",
    "ImitationConfig",
    "ImitationError",
    "TrainSummary",
    "evaluate",
    "load_policy",
    "save_policy",
    "train",
    "wilson",
]
