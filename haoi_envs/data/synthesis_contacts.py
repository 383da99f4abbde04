"""What the synthesis reads of a simulation's contacts: hand-object contact counts and the depth
of the hand's deepest penetration (into the object, or into anything while placing the hand)."""

from __future__ import annotations

import mujoco

from haoi_envs.envs.manipulation_scene import ManipulationScene


class ContactReadout:
    """Reads the hand's contacts in a scene's simulation states.

    Args:
        scene: the scene (its geoms' hand flags and object parts).
        moved_part: index of the part the sequences move.

    Attributes:
        hand_geom: ``(ngeom,)`` bool, the hand's geoms.
        moved_geom: ``(ngeom,)`` bool, the moved part's geoms.
        obj_geom: ``(ngeom,)`` bool, the object's geoms.
    """

    def __init__(self, scene: ManipulationScene, moved_part: int):
        self.hand_geom = scene.hand_geom
        self.moved_geom = scene.geom_part == moved_part
        self.obj_geom = scene.geom_part >= 0

    def measure(self, data: mujoco.MjData) -> tuple[int, int, float]:
        """(hand-object contacts, contacts with the moved part, deepest penetration m) in
        ``data``'s contacts (from its last collision pass)."""
        d = data
        nc = d.ncon
        if nc == 0:
            return 0, 0, 0.0
        g = d.contact.geom[:nc]
        dist = d.contact.dist[:nc]
        h1, h2 = self.hand_geom[g[:, 0]], self.hand_geom[g[:, 1]]
        o1, o2 = self.obj_geom[g[:, 0]], self.obj_geom[g[:, 1]]
        ho = (h1 & o2) | (h2 & o1)
        if not ho.any():
            return 0, 0, 0.0
        mv = (h1 & self.moved_geom[g[:, 1]]) | (h2 & self.moved_geom[g[:, 0]])
        pen = float(max(0.0, -dist[ho].min()))
        return int(ho.sum()), int(mv.sum()), pen

    def hand_penetration(self, data: mujoco.MjData) -> float:
        """Deepest penetration of the hand into the object or the floor in ``data``'s contacts,
        m (0 without any)."""
        d = data
        nc = d.ncon
        if nc == 0:
            return 0.0
        g = d.contact.geom[:nc]
        h = self.hand_geom[g[:, 0]] | self.hand_geom[g[:, 1]]
        if not h.any():
            return 0.0
        return float(max(0.0, -d.contact.dist[:nc][h].min()))
