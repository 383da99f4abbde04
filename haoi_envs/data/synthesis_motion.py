"""The synthesis' manipulation phases (5-6): drive the grasped part to the goal, then hold.

The wrist follows a reference carried along with the grasped part: the wrist pose at the grasp
turned about the joint axis (revolute) or slid along it (prismatic) by the joint's change, on a
smoothstep profile over a duration that follows from the grasp point's path and the configured
speed. While holding, the reference leads the goal by the part's remaining lag (every
:data:`CORRECT_EVERY` steps). Frames are recorded over both phases.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from haoi_envs.data.grasps import GraspPlan
from haoi_envs.data.mounted_hand import wrist_local

if TYPE_CHECKING:
    from haoi_envs.data.synthesis import SequenceSimulator, SynthesisConfig

CORRECT_EVERY = 10
"""Steps between lag corrections of the reference during the hold."""
CORRECT_GAIN = 0.5
"""Fraction of the remaining joint error added to the reference lead at each correction."""


@dataclass(frozen=True)
class Recording:
    """The manipulation phase's frames (manipulate, then hold).

    Attributes:
        hand_qpos: (T, 27) simulator hand joints (mounted frame).
        keypoints: (T, 21, 3) m.
        object_q: (T, J).
        contacts: (T,) hand-object contacts.
        moved_contacts: (T,) contacts with the moved part.
        penetration: (T,) m.
        duration: manipulation time, s.
        frame_dt: time between frames, s.
    """

    hand_qpos: np.ndarray
    keypoints: np.ndarray
    object_q: np.ndarray
    contacts: np.ndarray
    moved_contacts: np.ndarray
    penetration: np.ndarray
    duration: float
    frame_dt: float


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3x^2 - 2x^3`` on [0, 1] (zero velocity at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def wrist_path(sim: SequenceSimulator, plan: GraspPlan, deltas: np.ndarray) -> np.ndarray:
    """Mounted wrist targets (N, 6) for the grasp wrist pose carried by joint changes.

    Revolute: the wrist position turns about the joint axis (the mount's x) through the
    joint origin and the first wrist hinge turns by the same angle; prismatic: the wrist
    slides along the axis.

    Args:
        sim: the simulator (its mount, joint type and joint origin).
        plan: the grasp.
        deltas: (N,) joint changes since the start, rad or m.

    Returns:
        (N, 6) wrist joint targets (slides m, hinges rad).
    """
    base = wrist_local(sim.mount, plan.wrist_pos + plan.press, plan.wrist_rot)
    out = np.repeat(base[None], len(deltas), axis=0)
    if sim.joint_type == "revolute":
        o = sim.mount.T @ sim.origin
        r = base[:3] - o
        c, s = np.cos(deltas), np.sin(deltas)
        out[:, 0] = o[0] + r[0]
        out[:, 1] = o[1] + c * r[1] - s * r[2]
        out[:, 2] = o[2] + s * r[1] + c * r[2]
        out[:, 3] = base[3] + deltas
    else:
        out[:, 0] = base[0] + deltas
    return out


def motion_duration(sim: SequenceSimulator, plan: GraspPlan, span: float) -> float:
    """The manipulation's duration, s: the grasp point's path (an arc of at least 5 cm radius,
    or the slide) at the configured speed, clipped to the configured shortest and longest.

    Args:
        sim: the simulator (its settings, joint type, axis and origin).
        plan: the grasp.
        span: the joint's change, rad or m.
    """
    return path_duration(sim.joint_type, sim.axis, sim.origin, plan.point, span, sim.config)


MIN_ARC_RADIUS = 0.05
"""A revolute grasp point's path is timed as an arc of at least this radius, m."""


def path_duration(
    joint_type: str,
    axis: np.ndarray,
    origin: np.ndarray,
    point: np.ndarray,
    span: float,
    config: SynthesisConfig,
) -> float:
    """The manipulation's duration, s, for a grasp point moved by a joint's change: the point's
    path (an arc of at least :data:`MIN_ARC_RADIUS` about the axis, or the slide) at
    ``config.speed``, clipped to ``[config.min_motion_s, config.max_motion_s]``.

    Args:
        joint_type: ``"revolute"`` or ``"prismatic"``.
        axis: (3,) unit joint axis, object frame.
        origin: (3,) a point on the axis, object frame, m.
        point: (3,) the grasp point, object frame, m.
        span: the joint's change, rad or m.
        config: the synthesis settings.
    """
    if joint_type == "revolute":
        r = float(np.linalg.norm(np.cross(axis, np.asarray(point) - np.asarray(origin))))
        length = abs(span) * max(r, MIN_ARC_RADIUS)
    else:
        length = abs(span)
    return float(np.clip(length / config.speed, config.min_motion_s, config.max_motion_s))


def manipulate(
    sim: SequenceSimulator,
    plan: GraspPlan,
    grasp_q: np.ndarray,
    q_goal: np.ndarray,
    ctrl: np.ndarray,
) -> Recording:
    """Phases 5-6: move the part along the joint to the goal, then hold (leading the
    reference by the part's remaining lag); frames are recorded over both.

    Args:
        sim: the simulator, its data holding the settled grasp.
        plan: the grasp.
        grasp_q: (6,) wrist joints of the grasp pose (backed off until clear).
        q_goal: (J,) goal joint state.
        ctrl: (nu,) the actuator targets so far (the wrist's are overwritten each step).

    Returns:
        The recorded frames (``sim.config.frames`` of them).
    """
    cfg = sim.config
    m, d = sim.model, sim.data
    dt = m.opt.timestep
    j = sim.joint
    q0 = float(d.qpos[sim.scene.obj_qpos_adr[j]])
    span = float(q_goal[j] - q0)
    plan_q = grasp_q
    dur = motion_duration(sim, plan, span)
    n_move = max(2, round(dur / dt))
    n_hold = max(1, round(cfg.hold_s / dt))
    deltas = span * smoothstep(np.arange(1, n_move + 1) / n_move)
    path = wrist_path(sim, plan, deltas)
    # Start the path from where the wrist target was (the clearance back-off included).
    path += plan_q - wrist_local(sim.mount, plan.wrist_pos + plan.press, plan.wrist_rot)
    total = n_move + n_hold
    T = cfg.frames
    frame_steps = np.round(np.linspace(0, total, T)).astype(int)
    qpos_rec = np.empty((T, 27))
    kp_rec = np.empty((T, 21, 3))
    oq_rec = np.empty((T, sim.obj.num_joints))
    con = np.empty(T, dtype=np.int64)
    mcon = np.empty(T, dtype=np.int64)
    pen = np.empty(T)
    hand_adr = sim.scene.hand_qpos_adr
    kp_ids = sim.scene.kp_site_ids
    oadr = sim.scene.obj_qpos_adr
    readout = sim.contact_readout
    fi = 0
    step = 0

    def record(i: int) -> None:
        qpos_rec[i] = d.qpos[hand_adr]
        kp_rec[i] = d.site_xpos[kp_ids]
        oq_rec[i] = d.qpos[oadr]
        con[i], mcon[i], pen[i] = readout.measure(d)

    while fi < T and frame_steps[fi] == 0:
        record(fi)
        fi += 1
    last = path[-1].copy()
    shift = plan_q - wrist_local(sim.mount, plan.wrist_pos + plan.press, plan.wrist_rot)
    corr = 0.0
    max_corr = cfg.max_correction * (1.0 if sim.joint_type == "revolute" else 0.15)
    jadr = sim.scene.obj_qpos_adr[j]
    while step < total:
        if step < n_move:
            ctrl[:6] = path[step]
        else:
            if (step - n_move) % CORRECT_EVERY == 0:
                # The part lags the hand a little: lead the reference by the remaining error,
                # only ever further along the motion (pulling back would let go of pushes).
                now = float(d.qpos[jadr])
                sgn = 1.0 if span >= 0 else -1.0
                err = float(q_goal[j]) - now
                corr = sgn * float(np.clip(sgn * (corr + CORRECT_GAIN * err), 0.0, max_corr))
                last = wrist_path(sim, plan, np.array([span + corr]))[0] + shift
            ctrl[:6] = last
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        step += 1
        while fi < T and frame_steps[fi] == step:
            mujoco.mj_forward(m, d)
            record(fi)
            fi += 1
    return Recording(qpos_rec, kp_rec, oq_rec, con, mcon, pen, dur, total * dt / (T - 1))
