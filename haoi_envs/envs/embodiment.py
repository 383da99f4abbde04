"""Embodiments: the hand that acts in a manipulation scene.

An :class:`Embodiment` turns an articulated object's scene element
(:class:`~haoi_envs.scene.SceneElement`) into a compiled MuJoCo model that contains the object and
one hand attached beside it, and names the hand's parts with :class:`HandNames`. Every
hand has the same layout, so environments, datasets and replay treat them alike:

* a 6-DoF actuated wrist: three slide joints along the world axes (the wrist position, metres)
  followed by three hinges x, y, z (intrinsic Euler angles: wrist orientation
  ``Rx(a) @ Ry(b) @ Rz(c)``), each with a position actuator;
* finger joints with position actuators (21 for the MANO-like hand, 20 actuators over 24 joints
  for the ShadowHand);
* 21 keypoint sites in MANO-21 order and a palm site whose z axis points out of the palm.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import mujoco

from haoi_envs.mjcf import MjcfFragment
from haoi_envs.scene import SceneElement


@dataclass(frozen=True)
class HandNames:
    """Names of a hand's elements inside a compiled scene.

    Attributes:
        wrist_joint_names: 6 joints: slides x, y, z then hinges x, y, z.
        finger_joint_names: the hand's other joints.
        actuator_names: wrist actuators (6, in wrist-joint order) then finger actuators.
        keypoint_site_names: 21 sites in MANO-21 order.
        palm_site: a site at the palm centre.
        palm_z_out: whether the palm site's z axis points out of the palm (``False``: it points
            out of the back of the hand, as in the MANO-like hand frame).
    """

    wrist_joint_names: tuple[str, ...]
    finger_joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    keypoint_site_names: tuple[str, ...]
    palm_site: str
    palm_z_out: bool = True

    @property
    def num_finger_actuators(self) -> int:
        """Number of finger actuators (all actuators after the six wrist ones)."""
        return len(self.actuator_names) - 6


class Embodiment(abc.ABC):
    """A hand that can be placed into a scene with an articulated object."""

    #: Short name used in environment ids, e.g. ``"MANO"`` or ``"Shadow"``.
    name: str = ""

    @abc.abstractmethod
    def build(self, obj: SceneElement | MjcfFragment) -> tuple[mujoco.MjModel, HandNames]:
        """Compiles a scene with the object and this hand.

        Args:
            obj: the object's scene element (``ArticulatedObject.to_element()``), or its
                already-prefixed MJCF fragment (``ArticulatedObject.to_mjcf()``).

        Returns:
            The compiled model and the names of the hand's elements in it.
        """
