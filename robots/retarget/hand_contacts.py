"""The hand's contacts from MuJoCo's own collision detection, found once per configuration.

The ``"object"`` mode's collision limit
(:class:`~robots.retarget.object_terms.MarginCollisionLimit`) and its push-out task
(:class:`~robots.retarget.object_terms.PenetrationTask`) both need the contacts of the hand's
collision geoms with the scene and with each other, and their gradients, at the same
configuration: the push-out's overlapping pairs are the limit's pairs closer than 0.
:class:`HandContacts` runs ``mj_collision`` (with the margins raised to the limit's detection
distance) and the gradients once per configuration and serves both, and the frame's penetration
check before its first step, which sees the same configuration as that step (without the
solver's velocity prediction, ``RetargetConfig.prediction = 0``, the default): 1.4 detections a
frame instead of 3.3 (24 test sequences of four categories).
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np


def hand_bodies(model: mujoco.MjModel, hand_geoms: np.ndarray) -> np.ndarray:
    """(nbody,) bool: the bodies of the hand's collision geoms ``hand_geoms`` (the ones whose
    contact Jacobians :func:`contact_gradients` needs)."""
    moving = np.zeros(model.nbody, dtype=bool)
    moving[model.geom_bodyid[np.asarray(hand_geoms, dtype=np.int64)]] = True
    moving[0] = False
    return moving


def contact_gradients(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    idx: np.ndarray,
    moving: np.ndarray | None = None,
) -> np.ndarray:
    """Gradients of the signed distances of ``data``'s contacts ``idx`` (of the last
    ``mj_collision``): ``d d / d q = n^T (J_2(p) - J_1(p))`` at each contact point ``p`` along its
    normal ``n`` (geom 1 to geom 2), ``J_k`` the point Jacobian of geom k's body (zero for the
    world body, which is skipped).

    Args:
        model: the model.
        data: its data, after ``mj_collision``.
        idx: (C,) contact indices.
        moving: (nbody,) bool, the bodies whose Jacobians are computed (None: all but the
            world). The IK freezes every dof but the hand's, so a body that only the frozen
            dofs move (the object's) adds nothing the QP can use: its columns are left zero.

    Returns:
        (len(idx), nv) gradients, m per dof unit.
    """
    if len(idx) == 0:
        return np.zeros((0, model.nv))
    con = data.contact
    bodies = model.geom_bodyid[con.geom[idx]]  # (C, 2)
    use = bodies > 0 if moving is None else moving[bodies]
    pos = con.pos[idx]
    jac = np.zeros((len(idx), 2, 3, model.nv))
    for r, k in zip(*np.nonzero(use), strict=True):
        mujoco.mj_jac(model, data, jac[r, k], None, pos[r], int(bodies[r, k]))
    return np.einsum("ci,cin->cn", con.frame[idx, :3], jac[:, 1] - jac[:, 0])


class HandContacts:
    """The contacts within ``detection`` that involve a hand geom, and their gradients, computed
    once per configuration (its ``qpos``; the kinematics must be current, as
    ``mink.Configuration`` keeps them).

    ``mj_collision`` runs with every colliding geom's and pair's margin raised to ``detection``
    for the call (restored after), so pairs up to ``detection`` apart come back with their true
    signed distances; the overlaps are those below 0. (A pair of boxes or convex meshes can give
    other contact points with a margin than without one: in 7,734 push-out evaluations over 42
    test sequences of the seven categories, 16 found another number of overlapping contacts
    than a collision without margins does.)

    Args:
        model: the MuJoCo model.
        hand_geoms: (H,) hand collision geom ids.
        detection: pairs closer than this are returned, m.
    """

    def __init__(self, model: mujoco.MjModel, hand_geoms: np.ndarray, detection: float):
        self.model = model
        self.detection = float(detection)
        self._hand = np.zeros(model.ngeom, dtype=bool)
        self._hand[np.asarray(hand_geoms, dtype=np.int64)] = True
        self._moving = hand_bodies(model, hand_geoms)
        self._collide = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        self._key: tuple[int, bytes] | None = None
        self._dist = np.zeros(0)
        self._grad = np.zeros((0, model.nv))

    def detect(self, data: mujoco.MjData) -> np.ndarray:
        """Runs the detection on ``data`` (kinematics current) and returns the indices (C,) of
        its contacts (``data.contact``) within :attr:`detection` that involve a hand geom."""
        m = self.model
        margin, pair_margin = m.geom_margin.copy(), m.pair_margin.copy()
        m.geom_margin[self._collide] = self.detection
        m.pair_margin[:] = self.detection
        try:
            mujoco.mj_collision(m, data)
        finally:
            m.geom_margin[:], m.pair_margin[:] = margin, pair_margin
        nc = data.ncon
        if nc == 0:
            return np.zeros(0, dtype=np.int64)
        geom = data.contact.geom[:nc]
        hand = self._hand[geom[:, 0]] | self._hand[geom[:, 1]]
        return np.flatnonzero(hand & (data.contact.dist[:nc] < self.detection))

    def at(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (C,) m and their gradients (C, nv) of the hand's contacts within
        :attr:`detection` at the configuration (:meth:`detect` and :func:`contact_gradients`,
        cached until its ``qpos`` changes; the returned arrays must not be modified)."""
        d = configuration.data
        key = (id(d), d.qpos.tobytes())
        if key != self._key:
            idx = self.detect(d)
            self._dist = d.contact.dist[idx].copy()
            self._grad = contact_gradients(self.model, d, idx, self._moving)
            self._dist.setflags(write=False)
            self._grad.setflags(write=False)
            self._key = key
        return self._dist, self._grad

    def forget(self) -> None:
        """Drops the cached contacts (the next :meth:`at` detects again), e.g. after the model's
        geom sizes or positions changed (the colliding geoms and the hand's bodies are read
        once, when the object is made)."""
        self._key = None
