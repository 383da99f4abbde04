"""Environment step throughput against raw ``mujoco.mj_step`` on the same model, same run.

For each registered id: the time of ``env.step`` (action mapping, physics, observation, reward,
contacts, checks) against ``mujoco.mj_step(model, data, nstep=frame_skip)`` on the env's own
compiled model from the same states. Target: overhead at most 1.25x raw physics time.

Run: ``python benchmarks/bench_env.py [--hand MANO|Shadow] [--steps 400]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import mujoco
import numpy as np

import haoi_envs  # noqa: F401
from haoi_envs.envs.registration import registered_ids


def bench(env_name: str, steps: int, frame_skip: int | None, repeats: int = 3):
    kw = {} if frame_skip is None else {"frame_skip": frame_skip}
    env = gym.make(env_name, **kw).unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, *env.action_space.shape)).astype(np.float32)
    best_env, best_raw = np.inf, np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        t = time.perf_counter()
        ctrls = []
        for a in actions:
            env.step(a)
            ctrls.append(env.data.ctrl.copy())
        best_env = min(best_env, time.perf_counter() - t)
        # Raw physics: same model, same initial state, same controls, frame_skip steps each.
        env.reset(seed=0)
        m, d = env.model, env.data
        t = time.perf_counter()
        for c in ctrls:
            d.ctrl[:] = c
            mujoco.mj_step(m, d, nstep=env.frame_skip)
        best_raw = min(best_raw, time.perf_counter() - t)
    env.close()
    return best_env / steps, best_raw / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--hand", default=None, help="MANO or Shadow (default: all registered)")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--frame-skip", type=int, default=None, help="default: the env's (20)")
    args = p.parse_args()
    print(f"{'environment':<32}{'env ms/step':>12}{'raw ms/step':>12}{'ratio':>8}")
    ratios = []
    for i in registered_ids(args.hand):
        try:
            e, r = bench(i, args.steps, args.frame_skip)
        except ImportError as err:
            print(f"{i:<32} skipped ({err})")
            continue
        ratios.append(e / r)
        print(f"{i:<32}{1e3 * e:>12.3f}{1e3 * r:>12.3f}{e / r:>8.3f}")
    print(f"mean ratio {np.mean(ratios):.3f}  max ratio {np.max(ratios):.3f}  (target <= 1.25)")


if __name__ == "__main__":
    main()
