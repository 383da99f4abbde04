"""The MANO-like hand as an :class:`~haoi_envs.envs.embodiment.Embodiment`."""

from __future__ import annotations

import mujoco
import numpy as np

from haoi_envs.envs.embodiment import Embodiment, HandNames
from haoi_envs.mjcf import MjcfFragment
from haoi_envs.scene import SceneElement, compose_model


class ManoEmbodiment(Embodiment):
    """The open MANO-like hand with a 6-DoF actuated wrist.

    Renders show the hand's 778-vertex skin; its collision capsules are hidden (they and all the
    physics are the same either way).

    Args:
        shape: (10,) shape parameters of the hand (``None``: the adult mean hand).
        prefix: name prefix of the hand's elements.
        show_collision: also render the collision capsules, under a translucent skin (debugging).
    """

    name = "MANO"

    def __init__(
        self,
        shape: np.ndarray | None = None,
        prefix: str = "hand/",
        *,
        show_collision: bool = False,
    ):
        self.shape = None if shape is None else np.asarray(shape, dtype=np.float64)
        self.prefix = prefix
        self.show_collision = show_collision

    def build(self, obj: SceneElement | MjcfFragment) -> tuple[mujoco.MjModel, HandNames]:
        from haoi_envs.hand import build_hand_element

        element, hand = build_hand_element(
            shape=self.shape, prefix=self.prefix, show_collision=self.show_collision
        )
        return compose_model([obj, element]), hand_names(hand)


def hand_names(hand) -> HandNames:
    """The :class:`HandNames` of a MANO-like hand (``haoi_envs.hand.HandMjcf``)."""
    return HandNames(
        wrist_joint_names=tuple(hand.wrist_joint_names),
        finger_joint_names=tuple(hand.finger_joint_names),
        actuator_names=tuple(hand.actuator_names),
        keypoint_site_names=tuple(hand.site_names),
        palm_site=hand.palm_site,
    )
