"""Physics replay: the ShadowHand tracks a retargeted trajectory on the real object.

This is the check that a retargeted motion really manipulates the object: the ShadowHand
environment's position actuators follow the retargeted targets (interpolated every physics step),
the object moves only through contact, and its joint trajectory is compared with the source's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import mujoco
import numpy as np

from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE
from haoi_envs.envs.registration import env_id
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.model_names import joint_qpos_adr, name_ids

if TYPE_CHECKING:
    from robots.envs.shadow_env import ShadowManipulationEnv

FLEX_JOINTS = tuple(f"{f}J{k}" for f in ("FF", "MF", "RF", "LF") for k in (1, 2))
"""Suffixes (after ``A_``) of the ShadowHand's finger flexion actuators (``J3`` is the knuckle's
abduction in this model, so it is not squeezed)."""


@dataclass(frozen=True)
class PhysicsReplayReport:
    """What the articulation did under a physics replay.

    Attributes:
        object_q: (T, J) object joint values reached, rad or m.
        source_q: (T, J) the source sequence's object joint values, rad or m.
        contacts: (T,) hand-object contacts per frame.
        final_error: |q - q_source| of the moved joint at the last frame, rad or m.
        max_error: the largest such error over the sequence, rad or m.
        joint: index of the moved joint.
        joint_type: "revolute" or "prismatic".
        followed: whether the articulation followed (final error within the task tolerance).
    """

    object_q: np.ndarray
    source_q: np.ndarray
    contacts: np.ndarray
    final_error: float
    max_error: float
    joint: int
    joint_type: str
    followed: bool

    def summary(self) -> str:
        """One line for a terminal."""
        k, unit = (57.29578, "deg") if self.joint_type == "revolute" else (100.0, "cm")
        j = self.joint
        return (
            f"object joint {j}: source {k * self.source_q[0, j]:.1f} -> "
            f"{k * self.source_q[-1, j]:.1f} {unit}, replay reached {k * self.object_q[-1, j]:.1f}"
            f" {unit} (final error {k * self.final_error:.1f} {unit}, max {k * self.max_error:.1f}"
            f"), contacts per frame {self.contacts.mean():.1f}: "
            + ("FOLLOWED" if self.followed else "DID NOT FOLLOW")
        )


def physics_replay(
    result,
    category: str,
    source_q: np.ndarray,
    *,
    instance: int | None = 0,
    variant: str | None = None,
    frame_dt: float = 1.0 / 30.0,
    tolerance: float | None = None,
    squeeze: float = 0.2,
    start: np.ndarray | None = None,
) -> PhysicsReplayReport:
    """Replays a retargeted trajectory with the ShadowHand's actuators on the real object.

    Args:
        result: a retargeting result (``qpos``, ``joint_names``, ``ctrl``, ``actuator_names``),
            expressed in the object's canonical frame.
        category: object category.
        source_q: (T, J) object joint values of the source sequence, rad or m.
        instance: object instance.
        variant: object variant.
        frame_dt: seconds between frames of the sequence.
        tolerance: success tolerance (default: the environments' task tolerance).
        squeeze: extra flexion (rad) added to the finger flexion targets (:data:`FLEX_JOINTS`),
            so that fingers retargeted to touch the surface press on it and hold.
        start: (J,) object joint values at the start (default ``source_q[0]``): a dataset
            sequence's task ``start``, where the ShadowHand envs start it (and where the
            ``"object"`` retargeting mode puts the hand's first frame).

    Returns:
        The report.
    """
    made = gym.make(env_id(category, "Shadow"), instance=instance, variant=variant)
    env = cast("ShadowManipulationEnv", made.unwrapped)  # what the id registers
    env.reset(seed=0)
    m, d, s = env.model, env.data, env.scene
    source_q = np.asarray(source_q, dtype=np.float64)
    T = int(result.qpos.shape[0])
    if source_q.shape != (T, env.obj.num_joints):
        raise InvalidArgumentError(
            f"source_q must have shape ({T}, {env.obj.num_joints}), got {source_q.shape}"
        )
    jadr = joint_qpos_adr(m, result.joint_names)
    aid = name_ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, result.actuator_names)
    ctrl = np.array(result.ctrl, dtype=np.float64)
    if squeeze:
        flex = [
            k
            for k, n in enumerate(result.actuator_names)
            if str(n).rsplit("A_", 1)[-1] in FLEX_JOINTS
        ]
        lo, hi = m.actuator_ctrlrange[aid[flex]].T
        ctrl[:, flex] = np.clip(ctrl[:, flex] + squeeze, lo, hi)
    mujoco.mj_resetData(m, d)
    d.qpos[jadr] = result.qpos[0]
    q0 = source_q[0] if start is None else np.asarray(start, dtype=np.float64)
    if q0.shape != (env.obj.num_joints,):
        raise InvalidArgumentError(f"start must have shape ({env.obj.num_joints},), got {q0.shape}")
    s.set_object_q(d, q0)
    d.ctrl[aid] = ctrl[0]
    mujoco.mj_forward(m, d)
    moved = int(np.argmax(np.abs(source_q[-1] - source_q[0])))
    moved_part = [p.name for p in env.obj.parts].index(env.obj.joints[moved].part)
    nsub = max(1, round(frame_dt / m.opt.timestep))
    q_out = np.zeros_like(source_q)
    contacts = np.zeros(T, dtype=np.int64)
    q_out[0] = s.object_q(d)
    for t in range(1, T):
        c0, c1 = ctrl[t - 1], ctrl[t]
        for k in range(nsub):
            d.ctrl[aid] = c0 + (c1 - c0) * ((k + 1) / nsub)
            mujoco.mj_step(m, d)
        q_out[t] = s.object_q(d)
        parts, _ = s.contacts(d)
        contacts[t] = int(np.count_nonzero(parts == moved_part))
    err = np.abs(q_out[:, moved] - source_q[:, moved])
    tol = SUCCESS_TOLERANCE[env.obj.joint_type] if tolerance is None else tolerance
    env.close()
    return PhysicsReplayReport(
        object_q=q_out,
        source_q=source_q,
        contacts=contacts,
        final_error=float(err[-1]),
        max_error=float(err.max()),
        joint=moved,
        joint_type=env.obj.joint_type,
        followed=bool(err[-1] <= tol),
    )
