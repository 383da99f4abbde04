"""Articulated-object manipulation with the ShadowHand (``haoi_envs/<Category>-Shadow-v0``)."""

from __future__ import annotations

from haoi_envs.envs.manipulation_env import ManipulationEnv
from robots.envs.shadow_embodiment import ShadowEmbodiment


class ShadowManipulationEnv(ManipulationEnv):
    __doc__ = (
        "Open or close an articulated object with the Shadow Dexterous Hand.\n\n"
        "The hand (gymnasium-robotics' model) sits on an actuated 6-DoF wrist: ``nh = 30`` joints "
        "(6 wrist + WRJ1, WRJ0 and 22 finger joints, the distal ones coupled by tendons) and "
        "``nf = 20`` finger actuators, so the action has 26 entries: wrist-pose deltas, then the "
        "20 actuator targets, each in [-1, 1].\n\n" + (ManipulationEnv.__doc__ or "")
    )

    def __init__(self, category: str | None = "laptop", **kwargs):
        super().__init__(ShadowEmbodiment(), category=category, **kwargs)
