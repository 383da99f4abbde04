"""Tracking a planned hand trajectory in a registered environment with its own actions."""

from __future__ import annotations

import itertools

import numpy as np

LAG_STEPS = 2.0
"""The plan waits while the wrist target lags its frame by more than this many steps' travel."""
STOP_FRACTION = 0.5
"""Once the moved joint is within this fraction of the task's tolerance of its goal, the rest of
the plan is dropped and its next frame held (:func:`track_plan`'s ``stop_at_goal``)."""


def _within_step_limits(targets: np.ndarray, wrist_step: np.ndarray) -> np.ndarray:
    """Subdivides consecutive targets (T, nu) so no wrist target moves more than one step's
    limit between them; every actuator is interpolated alike, so fingers and wrist stay in step
    (the plan slows down where the env's wrist cannot keep its pace)."""
    out = [targets[0]]
    for a, b in itertools.pairwise(targets):
        k = max(1, int(np.ceil(np.max(np.abs(b[:6] - a[:6]) / wrist_step))))
        for i in range(1, k + 1):
            out.append(a + (b - a) * (i / k))
    return np.stack(out)


class PlanTracker:
    """Turns planned hand configurations into env actions, one per step.

    The plan is resampled to the env's control period, then slowed where its wrist moves faster
    than the env's wrist may in a step (all actuators together, so the grasp is kept).

    Args:
        env: the unwrapped environment (``actuator_targets``, ``tracking_action``, ``wrist_lag``).
        hand_qpos: (T, nh) planned hand joint positions.
        timestep: seconds between planned frames.
    """

    def __init__(self, env, hand_qpos: np.ndarray, timestep: float):
        self.env = env
        q = np.asarray(hand_qpos, dtype=np.float64)
        dt_env = float(env.model.opt.timestep) * env.frame_skip
        T = len(q)
        n = max(2, round((T - 1) * timestep / dt_env) + 1)
        src = np.linspace(0, T - 1, n)
        lo = np.floor(src).astype(int)
        hi = np.minimum(lo + 1, T - 1)
        w = (src - lo)[:, None]
        self.qpos = (1 - w) * q[lo] + w * q[hi]
        coarse = np.stack([env.actuator_targets(x) for x in self.qpos])
        self.targets = _within_step_limits(coarse, env.wrist_step)
        self.index = 0
        self.held = 0

    @property
    def num_targets(self) -> int:
        """Frames of the plan at the env's control rate."""
        return len(self.targets)

    def stop(self) -> None:
        """Drops the rest of the plan: the frame the next action tracks (the one after the last
        tracked while the plan advances) becomes the last, held from now on."""
        self.targets = self.targets[: self.index + 1]

    @property
    def done(self) -> bool:
        """Whether the plan's last frame is the current target."""
        return self.index >= len(self.targets) - 1

    def action(self) -> np.ndarray:
        """The action toward the current frame; advances the plan unless the wrist lags."""
        env = self.env
        t = self.targets[self.index]
        a = env.tracking_action(t)
        lag = env.wrist_lag(t)
        if self.done:
            self.held += 1
        elif lag <= LAG_STEPS:
            self.index += 1
        return a


def track_plan(
    env,
    plan,
    seed: int | None,
    max_steps: int | None,
    hold_steps: int,
    stop_at_goal: bool = True,
) -> dict:
    """Tracks a plan in a MANO-like environment from its first frame (see
    :meth:`TokenPolicy.run_episode <policies.lm.policy.TokenPolicy.run_episode>`).

    The tracking closes the loop on the task: with ``stop_at_goal``, once the moved joint is
    within :data:`STOP_FRACTION` of the tolerance of its goal (the env's ``joint_error``), the
    plan's remaining frames are dropped and the next one (:meth:`PlanTracker.stop`) is held for
    ``hold_steps``, so a plan that ends past the goal (within its tolerance, where the part's
    follow-through would carry it out) stops at it.

    Args:
        env: the environment the plan was made for (reset with ``seed`` again here, the hand
            at the plan's first frame).
        plan: the :class:`~policies.lm.policy.GeneratedSequence`.
        seed: the episode's seed.
        max_steps: the step limit (``None``: three steps per target plus the hold).
        hold_steps: steps the last frame is held.
        stop_at_goal: stop the plan once the joint is at the goal (above); ``False``: track
            every frame of the plan.

    Returns:
        ``success``, ``steps``, ``joint_error`` (rad or m), ``instruction``, ``plan``.
    """
    from haoi_envs.data.schema import HAND_QPOS, TIMESTEP

    # The same seed gives the same object and task; the hand starts at the plan's first
    # frame (a free approach from the env's standoff pose sweeps through the object).
    env.reset(seed=seed, options={"hand_qpos": plan.arrays[HAND_QPOS][0]})
    tracker = PlanTracker(env.unwrapped, plan.arrays[HAND_QPOS], plan.meta[TIMESTEP])
    limit = max_steps or (tracker.num_targets * 3 + hold_steps)
    near = STOP_FRACTION * float(env.unwrapped.task.tolerance)  # rad or m
    info: dict = {}
    steps = 0
    for steps in range(1, limit + 1):  # noqa: B007
        _, _, terminated, truncated, info = env.step(tracker.action())
        if terminated or truncated or (tracker.done and tracker.held >= hold_steps):
            break
        if stop_at_goal and not tracker.done and float(info.get("joint_error", np.inf)) <= near:
            tracker.stop()
    return {
        "success": bool(info.get("success", False)),
        "steps": steps,
        "joint_error": float(info.get("joint_error", np.nan)),
        "instruction": env.unwrapped.task.instruction,
        "plan": plan,
    }
