"""The floating ShadowHand as a :class:`haoi_envs.envs.embodiment.Embodiment`."""

from __future__ import annotations

import mujoco

from haoi_envs.envs.embodiment import Embodiment, HandNames
from haoi_envs.mjcf import MjcfFragment
from haoi_envs.scene import SceneElement
from robots.shadow.model import DEFAULT_PREFIX, build_shadow_scene


class ShadowEmbodiment(Embodiment):
    """The Shadow Dexterous Hand on an actuated 6-DoF wrist (26 actuators over 30 joints).

    Args:
        prefix: name prefix of the hand's elements.
    """

    name = "Shadow"

    def __init__(self, prefix: str = DEFAULT_PREFIX):
        self.prefix = prefix

    def build(self, obj: SceneElement | MjcfFragment) -> tuple[mujoco.MjModel, HandNames]:
        model, n = build_shadow_scene([obj], prefix=self.prefix)
        names = HandNames(
            wrist_joint_names=n.wrist_joint_names,
            finger_joint_names=n.finger_joint_names,
            actuator_names=n.actuator_names,
            keypoint_site_names=n.keypoint_site_names,
            palm_site=n.palm_site,
            palm_z_out=False,  # the Shadow palm site carries the MANO-like hand frame (z dorsal)
        )
        return model, names
