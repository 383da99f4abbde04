"""Names of the ShadowHand's elements in a compiled scene."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ShadowNames:
    """Prefixed names of the ShadowHand elements in a model.

    Attributes:
        prefix: the name prefix of every hand element, e.g. ``"shadow/"``.
        wrapper_body: the world-aligned wrapper body carrying the 6-DoF base.
        wrist_joint_names: the 6 base joints: slides x, y, z (m), then hinges x, y, z (rad).
        finger_joint_names: the 24 Shadow joints (WRJ1, WRJ0 and the 22 finger joints).
        actuator_names: 26 actuators: the 6 base servos, then the Shadow's 20.
        keypoint_site_names: the 21 keypoint sites, MANO-21 order.
        palm_site: palm-centre site whose frame is the MANO-like hand frame.
        hand_frame_site: site on the wrapper (identity orientation in the wrapper).
        geom_names: every hand geom (visual and collision).
        collision_geom_names: the hand geoms that collide with objects.
        coupling_tendon_names: the tendons coupling each finger's J1 and J0 (4).
    """

    prefix: str
    wrapper_body: str
    wrist_joint_names: tuple[str, ...]
    finger_joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    keypoint_site_names: tuple[str, ...]
    palm_site: str
    hand_frame_site: str
    geom_names: tuple[str, ...]
    collision_geom_names: tuple[str, ...]
    coupling_tendon_names: tuple[str, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All 30 hand joints: the base, then the Shadow's."""
        return self.wrist_joint_names + self.finger_joint_names
