"""The tracking expert's reference: retargeted frames as per-step actuator targets.

The frames are resampled to the env's control rate, converted to actuator targets, slowed down
where the wrist would have to move faster than the env's action allows (:func:`retime`), and the
four fingers' flexion targets are squeezed a little so that fingers on the surface press on it;
:func:`overshoot_tail` carries the hand on past the end, with the part, for a part that lags.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from haoi_envs.errors import InvalidArgumentError

FLEX_SUFFIXES = tuple(f"{f}J{k}" for f in ("FF", "MF", "RF", "LF") for k in (1, 2))
"""Suffixes (after ``A_``) of the ShadowHand's finger flexion actuators: ``J2`` (MCP flexion)
and ``J1`` (the PIP/DIP tendon). ``J3`` is the knuckle's abduction in this model (a +0.2 rad
"squeeze" there slid every fingertip 2 cm toward the thumb), so it is not squeezed."""
OVERSHOOT_STEPS = 20
"""The fewest env steps over which :func:`overshoot_tail` ramps the hand past the reference's
end (more after a large motion, at the reference's own pace)."""
OVERSHOOT_SPAN = 0.75
"""How far past the goal :func:`overshoot_tail` carries the hand by default, as a fraction of the
task's motion: enough to finish a motion that stalled, too little to make one the reference did
not (a hand that never moved the part is not kept)."""
WRIST_SPEED_FRACTION = 0.8
"""The retimed reference moves the wrist by at most this fraction of the env's per-step wrist
limit (``env.wrist_step``: 0.01 m, 0.05 rad), leaving the tracking action some slack."""


def resample(qpos: np.ndarray, timestep: float, env_dt: float) -> np.ndarray:
    """Resamples frames to the env's control period (linear interpolation).

    Args:
        qpos: (T, nh) frames, m and rad.
        timestep: seconds between frames.
        env_dt: seconds per env step.

    Returns:
        (R, nh) frames, one per env step, ``R = round((T - 1) timestep / env_dt) + 1`` (>= 2).
    """
    q = np.asarray(qpos, dtype=np.float64)
    if q.ndim != 2 or len(q) < 1:
        raise InvalidArgumentError(f"qpos must be (T, nh) frames, got {q.shape}")
    if not (timestep > 0 and env_dt > 0):
        raise InvalidArgumentError(
            f"timestep and env_dt must be positive seconds, got {timestep} and {env_dt}"
        )
    T = len(q)
    n = max(2, round((T - 1) * timestep / env_dt) + 1)
    src = np.linspace(0, T - 1, n)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, T - 1)
    w = (src - lo)[:, None]
    return (1 - w) * q[lo] + w * q[hi]


def retime(targets: np.ndarray, wrist_step: np.ndarray, fraction: float) -> np.ndarray:
    """Slows a per-step reference down where its wrist moves faster than the env allows.

    The env moves the wrist targets by at most ``wrist_step`` per step (the action's limit), so
    a reference that asks for more leaves the wrist behind while the fingers (set directly)
    follow the reference: the hand closes or opens away from the part. Each step ``k -> k+1`` is
    stretched to ``max(1, max_i |dq_i| / (fraction wrist_step_i))`` steps (linear interpolation),
    so no wrist coordinate moves by more than ``fraction`` of its limit per step; a reference
    within the limits is returned unchanged.

    Args:
        targets: (R, nu) actuator targets, one per env step; the first 6 are the wrist's.
        wrist_step: (6,) the env's per-step wrist limits, m and rad.
        fraction: allowed fraction of the limit, (0, 1].

    Returns:
        (R', nu) targets, ``R' >= R``, same first and last rows.
    """
    t = np.asarray(targets, dtype=np.float64)
    if len(t) < 2:
        return t
    step = np.asarray(wrist_step, dtype=np.float64) * fraction
    stretch = np.maximum(1.0, (np.abs(np.diff(t[:, :6], axis=0)) / step).max(axis=1))
    if not (stretch > 1.0).any():
        return t
    u = np.concatenate([[0.0], np.cumsum(stretch)])  # (R,) new time of each old step
    grid = np.minimum(np.arange(int(np.ceil(u[-1])) + 1, dtype=np.float64), u[-1])
    return np.stack([np.interp(grid, u, t[:, k]) for k in range(t.shape[1])], axis=1)


def reference_targets(
    env,
    qpos: np.ndarray,
    timestep: float,
    squeeze: float = 0.2,
    wrist_fraction: float | None = WRIST_SPEED_FRACTION,
) -> np.ndarray:
    """The expert's per-step actuator targets for retargeted frames.

    Args:
        env: the unwrapped ShadowHand env (``actuator_targets``, ``wrist_step``).
        qpos: (T, nh) retargeted hand joint positions in the env's hand joint order, m and rad.
        timestep: seconds between frames.
        squeeze: extra flexion (rad) on the finger flexion actuators (:data:`FLEX_SUFFIXES`),
            clipped to their range.
        wrist_fraction: :func:`retime` the reference so that the wrist moves by at most this
            fraction of the env's per-step limit (``None``: the sequence's own speed, even where
            the wrist cannot follow).

    Returns:
        (R, nu) actuator targets, one per env step (m, rad); the expert's action at step t is
        ``env.tracking_action(targets[min(t, R - 1)])``.
    """
    dt = float(env.model.opt.timestep) * env.frame_skip
    frames = resample(qpos, timestep, dt)
    targets = np.stack([env.actuator_targets(q) for q in frames])
    if wrist_fraction is not None:
        if not 0.0 < wrist_fraction <= 1.0:
            raise InvalidArgumentError(
                f"wrist_fraction must be in (0, 1] (or None), got {wrist_fraction}"
            )
        targets = retime(targets, np.asarray(env.wrist_step), wrist_fraction)
    if squeeze:
        m = env.model
        names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in env.scene.actuator_ids
        ]
        flex = [k for k, n in enumerate(names) if str(n).rsplit("A_", 1)[-1] in FLEX_SUFFIXES]
        lo, hi = env.scene.ctrl_range[flex].T
        targets[:, flex] = np.clip(targets[:, flex] + squeeze, lo, hi)
    return targets


def overshoot_tail(
    env,
    targets: np.ndarray,
    joint: int,
    start: float,
    goal: float,
    span: float = OVERSHOOT_SPAN,
    steps: int = OVERSHOOT_STEPS,
) -> np.ndarray:
    """Appends steps that carry the hand on past the reference's end, with the part.

    The ShadowHand's fingers and palm are thicker than the human's, so a part it pushes or pulls
    can end a few degrees behind the hand, stalled short of the goal (a laptop lid pushed shut
    from far open, an eyeglasses temple). After the last reference row, the hand's wrist is moved
    rigidly with the moved part as if its joint went on from ``goal`` by up to ``span`` times the
    task's motion in the task's direction (ramped in over at least ``steps`` steps), the fingers
    held as in the last row. The env ends an episode on success, so the tail only plays where the
    part has not yet reached the goal; it then pushes on instead of holding. It is not clipped to
    the joint's range: a lid stalled short of shut is pressed on against its stop. Nor does it go
    faster than the reference did on average: for a large motion the ramp takes more than
    ``steps`` steps, one per ``|goal - start| / R`` of joint motion (R reference rows); a 1.83
    rad stapler closing of 62 rows, its tail ramped in over 20 steps, would carry the wrist 2.3
    times as fast as the motion itself, faster than a pinch holding the arm can follow.

    Args:
        env: the unwrapped ShadowHand env (its ``obj``).
        targets: (R, nu) the expert's per-step actuator targets (the first 6: the wrist's, m
            and rad).
        joint: the moved joint.
        start: the task's start value of the joint, rad or m.
        goal: its goal value.
        span: how far past the goal, as a fraction of ``|goal - start|`` (0: no tail).
        steps: shortest tail, env steps (longer at the reference's own pace, above).

    Returns:
        (R + n, nu) targets, ``n >= steps`` the tail's length (``targets`` itself if ``span`` or
        ``steps`` is 0).
    """
    from robots.shadow.wrist_pose import carry_wrist

    t = np.asarray(targets, dtype=np.float64)
    if span < 0 or steps < 0:
        raise InvalidArgumentError(f"span and steps must be >= 0, got {span} and {steps}")
    if span == 0 or steps == 0 or len(t) == 0:
        return t
    obj = env.obj
    part = obj.part_index(obj.joints[joint].part)
    q0 = np.zeros(obj.num_joints)
    q0[joint] = goal
    inv0 = np.linalg.inv(obj.part_pose(part, q0))
    # As many steps as the reference took for as much joint motion, at least ``steps``.
    steps = max(int(steps), math.ceil(span * len(t) - 1e-9))
    last = t[-1]
    tail = np.repeat(last[None], steps, axis=0)
    for k in range(steps):
        q = q0.copy()
        q[joint] = goal + (goal - start) * span * (k + 1) / steps
        tail[k, :6] = carry_wrist(last[:6], obj.part_pose(part, q) @ inv0)
    return np.concatenate([t, tail])
