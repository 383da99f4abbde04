"""The tracking expert's reference: retargeted frames as per-step actuator targets."""

from __future__ import annotations

import mujoco
import numpy as np

from haoi_envs.errors import InvalidArgumentError

FLEX_SUFFIXES = tuple(f"{f}J{k}" for f in ("FF", "MF", "RF", "LF") for k in (1, 2, 3))
"""Suffixes (after ``A_``) of the ShadowHand's finger flexion actuators."""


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


def reference_targets(env, qpos: np.ndarray, timestep: float, squeeze: float = 0.2) -> np.ndarray:
    """The expert's per-step actuator targets for retargeted frames.

    Args:
        env: the unwrapped ShadowHand env (``actuator_targets``).
        qpos: (T, nh) retargeted hand joint positions in the env's hand joint order, m and rad.
        timestep: seconds between frames.
        squeeze: extra flexion (rad) on the finger flexion actuators, clipped to their range.

    Returns:
        (R, nu) actuator targets, one per env step (m, rad); the expert's action at step t is
        ``env.tracking_action(targets[min(t, R - 1)])``.
    """
    dt = float(env.model.opt.timestep) * env.frame_skip
    frames = resample(qpos, timestep, dt)
    targets = np.stack([env.actuator_targets(q) for q in frames])
    if squeeze:
        m = env.model
        names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in env.scene.actuator_ids
        ]
        flex = [k for k, n in enumerate(names) if str(n).rsplit("A_", 1)[-1] in FLEX_SUFFIXES]
        lo, hi = env.scene.ctrl_range[flex].T
        targets[:, flex] = np.clip(targets[:, flex] + squeeze, lo, hi)
    return targets
