"""The physics check of a MANO-like sequence: replayed in MuJoCo, does the joint reach its target?

The MANO-like hand of the registered environment (``haoi_envs/<Category>-MANO-v0``) starts at the
sequence's first frame with the object at its first joint state; its position actuators then
follow the sequence's hand configurations (targets interpolated every 2 ms physics step), and
the object moves only through contact. The sequence passes when the moved joint ends within the
environments' task tolerance (5 degrees, 2 cm) of the target. Real and generated sequences go
through the same check, so their rates compare.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from haoi_envs.data.schema import HAND_QPOS, JOINT, OBJECT_Q, TIMESTEP
from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE
from haoi_envs.envs.registration import env_id
from policies.lm.errors import LMInputError

SETTLE_S = 0.3
"""Seconds the last frame's targets are held before the joint is read."""


@dataclass(frozen=True)
class PhysicsCheck:
    """What a sequence did to the object under physics.

    Attributes:
        joint: the moved joint.
        start: its value at the start, rad or m.
        target: the value it had to reach.
        reached: the value it reached.
        error: ``|reached - target|``.
        tolerance: the success tolerance.
        moved_right_way: the joint moved in the target's direction (by over a tenth of the
            asked change).
        success: ``error <= tolerance``.
        contacts: mean hand-object contacts per frame.
        penetration_mm: the deepest hand-object penetration of the replay (MuJoCo's contact
            distance below zero), mm.
    """

    joint: int
    start: float
    target: float
    reached: float
    error: float
    tolerance: float
    moved_right_way: bool
    success: bool
    contacts: float
    penetration_mm: float = 0.0


def _deepest_penetration(scene, d) -> float:
    """The deepest hand-object contact penetration now, m (0: none)."""
    nc = d.ncon
    if nc == 0:
        return 0.0
    g = d.contact.geom[:nc]
    hand, part = scene.hand_geom, scene.geom_part
    pair = (hand[g[:, 0]] & (part[g[:, 1]] >= 0)) | (hand[g[:, 1]] & (part[g[:, 0]] >= 0))
    if not pair.any():
        return 0.0
    return float(max(0.0, -d.contact.dist[:nc][pair].min()))


def physics_check(
    sequence: Mapping,
    category: str,
    instance: int | None,
    variant: str | None = None,
    target: float | None = None,
    tolerance: float | None = None,
    env=None,
) -> PhysicsCheck:
    """Replays a sequence with the MANO-like hand's actuators and reads where the joint got to.

    Args:
        sequence: dataset-format arrays: ``hand_qpos`` (T, 27), ``object_q`` (T, J) (its first
            row is the start state), ``joint``, ``timestep`` (s).
        category: the object's category.
        instance: its instance.
        variant: its variant.
        target: the moved joint's target (default: the sequence's last ``object_q`` row).
        tolerance: success tolerance (default: the environments' task tolerance).
        env: an unwrapped MANO-like environment of that object to reuse (its state is reset).

    Raises:
        LMInputError: missing keys or mismatched shapes.
    """
    for key in (HAND_QPOS, OBJECT_Q):
        if key not in sequence:
            raise LMInputError(key, "missing from the sequence")
    qpos = np.asarray(sequence[HAND_QPOS], dtype=np.float64)
    oq = np.asarray(sequence[OBJECT_Q], dtype=np.float64)
    j = int(np.asarray(sequence.get(JOINT, 0)))
    dt = float(np.asarray(sequence.get(TIMESTEP, 1.0 / 90.0)))
    own = env is None
    if own:
        env = gym.make(env_id(category, "MANO"), instance=instance, variant=variant).unwrapped
        env.reset(seed=0)
    try:
        m, d, s = env.model, env.data, env.scene
        if qpos.ndim != 2 or qpos.shape[1] != s.num_hand_joints or oq.shape[0] != qpos.shape[0]:
            raise LMInputError(
                HAND_QPOS,
                f"expected (T, {s.num_hand_joints}) with object_q "
                f"(T, J), got {qpos.shape} and {oq.shape}",
            )
        tgt = float(oq[-1, j] if target is None else target)
        tol = SUCCESS_TOLERANCE[env.obj.joints[j].type] if tolerance is None else tolerance
        mujoco.mj_resetData(m, d)
        d.qpos[s.hand_qpos_adr] = qpos[0]
        s.set_object_q(d, oq[0])
        mujoco.mj_forward(m, d)
        ctrl = np.stack([env.actuator_targets(q) for q in qpos])
        ids = s.actuator_ids
        d.ctrl[ids] = ctrl[0]
        nsub = max(1, round(dt / m.opt.timestep))
        moved_part = env.obj.part_index(env.obj.joints[j].part)
        contacts, deepest = [], 0.0
        for t in range(1, len(qpos)):
            c0, c1 = ctrl[t - 1], ctrl[t]
            for k in range(nsub):
                d.ctrl[ids] = c0 + (c1 - c0) * ((k + 1) / nsub)
                mujoco.mj_step(m, d)
            parts, _ = s.contacts(d)
            contacts.append(int(np.count_nonzero(parts == moved_part)))
            deepest = max(deepest, _deepest_penetration(s, d))
        mujoco.mj_step(m, d, nstep=max(1, round(SETTLE_S / m.opt.timestep)))
        reached = float(s.object_q(d)[j])
    finally:
        if own:
            env.close()
    start = float(oq[0, j])
    ask = tgt - start
    err = abs(reached - tgt)
    right = bool(abs(ask) > 0 and (reached - start) * np.sign(ask) > 0.1 * abs(ask))
    return PhysicsCheck(
        j,
        start,
        tgt,
        reached,
        err,
        tol,
        right,
        bool(err <= tol),
        float(np.mean(contacts)) if contacts else 0.0,
        1000.0 * deepest,
    )
