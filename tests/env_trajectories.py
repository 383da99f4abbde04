"""Short recorded trajectories of the environments, for the determinism fixture.

It holds no tests. ``tests/test_reward.py`` replays the cases below and compares them with
``tests/data/env_trajectories.npz``, recorded from the code before the reward moved into the task
and the step was made faster; both had to leave every number unchanged.

Regenerate (only when a behaviour change is intended, and say so in the change):
``python tests/env_trajectories.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import haoi_envs  # noqa: F401
from haoi_envs.constants import CATEGORIES
from haoi_envs.envs.registration import articulated_id, env_id

FIXTURE = Path(__file__).parent / "data" / "env_trajectories.npz"
TINY_CABINET = Path(__file__).parent / "data" / "tiny_cabinet.xml"
STEPS = 16
"""Environment steps per case (0.64 s at 25 Hz): the palm reaches the region and touches it."""
NUMERIC_INFO = (
    "success", "joint_error", "num_contacts", "diverged", "reward_reach", "reward_contact",
    "reward_joint", "reward_success", "reward_ctrl",
)  # fmt: skip


def approach_action(env, rng: np.random.Generator) -> np.ndarray:
    """Palm forward along its normal at full speed, fingers half closed, plus seeded noise."""
    u = env.unwrapped
    a = rng.uniform(-0.3, 0.3, u.action_space.shape)
    a[:3] += u.scene.palm_rotation(u.data)[:, 2]
    a[6:] += 0.5
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def _rollout(
    env, seed: int, steps: int = STEPS, hook: Callable[[Any, int], None] | None = None
) -> dict[str, np.ndarray]:
    """Observations (T + 1), rewards, flags and numeric info (T + 1, the reset's first; NaN
    where the reset's info has no such key)."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    obs_l, infos = [obs], [info]
    rew, term, trunc = [], [], []
    for t in range(steps):
        if hook is not None:
            hook(env, t)
        obs, r, te, tr, info = env.step(approach_action(env, rng))
        obs_l.append(obs)
        infos.append(info)
        rew.append(r)
        term.append(te)
        trunc.append(tr)
        if te or tr:
            break
    out: dict[str, np.ndarray] = {
        "reward": np.array(rew, np.float64),
        "terminated": np.array(term, bool),
        "truncated": np.array(trunc, bool),
        "reset_info_keys": np.array(sorted(infos[0])),
        "step_info_keys": np.array(sorted(infos[-1])),
        "instruction": np.array(infos[-1]["instruction"]),
    }
    for k in NUMERIC_INFO:
        out[f"info_{k}"] = np.array([float(i.get(k, np.nan)) for i in infos])
    if isinstance(obs_l[0], dict):
        for k in obs_l[0]:
            out[f"obs_{k}"] = np.stack([o[k] for o in obs_l])
    else:
        out["obs"] = np.stack(obs_l)
    return out


def _diverge_at_3(env, t: int) -> None:
    if t == 3:
        env.unwrapped.data.qvel[:] = 1e12  # blows up the integrator


def _goal_at_2(env, t: int) -> None:
    if t == 2:
        u = env.unwrapped
        u.scene.set_object_q(u.data, u.task.goal)


def _dm_env_rollout(seed: int, steps: int = 6) -> dict[str, np.ndarray]:
    from haoi_envs.envs.dm_env_view import load

    env = load("laptop", seed=seed)
    ts = env.reset()
    obs, rew = [ts.observation["state"]], []
    a = np.full(env.action_spec().shape, 0.2)
    for _ in range(steps):
        ts = env.step(a)
        obs.append(ts.observation["state"])
        rew.append(ts.reward)
    return {"obs": np.stack(obs), "reward": np.array(rew, np.float64)}


def cases() -> dict[str, Callable[[], dict[str, np.ndarray]]]:
    """Every recorded case by name: each id of both hands, and special paths on a few."""
    out: dict[str, Callable[[], dict[str, np.ndarray]]] = {}
    for hand in ("MANO", "Shadow"):
        for k, c in enumerate(CATEGORIES):
            i = env_id(c, hand)
            out[i] = lambda i=i, k=k: _rollout(gym.make(i), seed=10 + k)
        a = articulated_id(hand)
        out[a] = lambda a=a: _rollout(gym.make(a, object=str(TINY_CABINET), task="close"), 3)
    out["points"] = lambda: _rollout(
        gym.make(env_id("laptop"), obs_mode="state+points", num_points=64), 4
    )
    out["random_instance"] = lambda: _rollout(gym.make(env_id("box"), instance=None), 5)
    out["close_drawer"] = lambda: _rollout(
        gym.make(env_id("cabinet"), task="close", variant="drawer"), 6
    )
    out["eyeglasses_joint1"] = lambda: _rollout(gym.make(env_id("eyeglasses"), joint=1), 7)
    out["diverged"] = lambda: _rollout(gym.make(env_id("laptop")), 8, hook=_diverge_at_3)
    out["success"] = lambda: _rollout(
        gym.make(env_id("stapler"), terminate_on_success=True), 9, hook=_goal_at_2
    )
    out["frame_skip_1"] = lambda: _rollout(gym.make(env_id("scissors"), frame_skip=1), 11)
    out["dm_env"] = lambda: _dm_env_rollout(0)
    return out


def record() -> dict[str, np.ndarray]:
    """Every case's arrays, keyed ``<case>:<array>``."""
    flat: dict[str, np.ndarray] = {}
    for name, run in cases().items():
        for k, v in run().items():
            flat[f"{name}:{k}"] = v
    return flat


if __name__ == "__main__":
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **record())
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size / 1024:.0f} KiB)")
