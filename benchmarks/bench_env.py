"""Environment step time against raw ``mujoco.mj_step`` on the same model, same run.

For each registered id: the time of ``env.step`` (action mapping, physics, observation, reward,
contacts, checks) against ``mujoco.mj_step(model, data, nstep=frame_skip)`` on the env's own
compiled model, from the same states with the same controls.

By default each repeat steps the environment through all ``--steps`` actions, then raw physics
through the controls the environment wrote, from the same reset state; the times are the fastest
repeat's of each, and the ratio is theirs. With ``--chunk N`` the two alternate in chunks of N
steps instead (raw physics from a copy of each chunk's start state, ``mj_copyData``), so that a
machine shared with other work slows both alike; the ratio is then the median over repeats of
each repeat's ratio (its range shown). Alternating costs the environment some cache misses at
each switch, so its ratios run a little higher than the default's. ``--clock cpu`` times with the
thread's CPU time, which leaves out the time other processes hold the core.

Target: every id at most 1.15x raw physics time, mean at most 1.1x.

Run: ``python benchmarks/bench_env.py [--hand MANO|Shadow] [--steps 400] [--repeats 3]
[--chunk 0] [--clock wall|cpu]``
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

TARGET_MAX, TARGET_MEAN = 1.15, 1.1
CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}
"""``cpu``: the thread's CPU time, which leaves out the time other processes hold the core."""


def bench(
    env_name: str,
    steps: int,
    frame_skip: int | None,
    repeats: int = 3,
    chunk: int = 0,
    clock=time.perf_counter,
) -> tuple[float, float, list[float]]:
    """Seconds per step of the environment and of raw physics, and the ratios.

    Returns:
        ``(env_s, raw_s, ratios)``: the fastest repeat's environment and raw physics seconds per
        step, and the ratio of every repeat (with ``chunk=0`` one, of the fastest times).
    """
    kw = {} if frame_skip is None else {"frame_skip": frame_skip}
    env = gym.make(env_name, **kw).unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, *env.action_space.shape)).astype(np.float32)
    m = env.model
    raw = mujoco.MjData(m)
    best_env, best_raw, ratios = np.inf, np.inf, []
    for _ in range(repeats):
        env.reset(seed=0)
        d = env.data
        t_env = t_raw = 0.0
        for lo in range(0, steps, chunk or steps):
            mujoco.mj_copyData(raw, m, d)  # the chunk's start state
            ctrls = []
            t = clock()
            for a in actions[lo : lo + (chunk or steps)]:
                env.step(a)
                ctrls.append(d.ctrl.copy())
            t_env += clock() - t
            # Raw physics: the same model, start state and controls, frame_skip steps each (by
            # default on the environment's own data, reset again).
            if chunk:
                rd = raw
            else:
                env.reset(seed=0)
                rd = d
            t = clock()
            for c in ctrls:
                rd.ctrl[:] = c
                mujoco.mj_step(m, rd, nstep=env.frame_skip)
            t_raw += clock() - t
        best_env, best_raw = min(best_env, t_env), min(best_raw, t_raw)
        ratios.append(t_env / t_raw)
    env.close()
    if not chunk:
        ratios = [best_env / best_raw]
    return best_env / steps, best_raw / steps, ratios


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--hand", default=None, help="MANO or Shadow (default: all registered)")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--frame-skip", type=int, default=None, help="default: the env's (20)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--chunk", type=int, default=0, help="alternate in chunks of this many steps")
    p.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    args = p.parse_args()
    clock = CLOCKS[args.clock]
    how = f"alternating in chunks of {args.chunk}" if args.chunk else "environment, then raw"
    print(f"clock: {args.clock}, {args.repeats} repeats of {args.steps} steps, {how}")
    spread = "  range" if args.chunk else ""
    print(f"{'environment':<32}{'env ms/step':>12}{'raw ms/step':>12}{'ratio':>8}{spread}")
    ratios = []
    for i in registered_ids(args.hand):
        try:
            e, r, rs = bench(i, args.steps, args.frame_skip, args.repeats, args.chunk, clock)
        except ImportError as err:
            print(f"{i:<32} skipped ({err})")
            continue
        ratio = float(np.median(rs))
        ratios.append(ratio)
        spread = f"  {min(rs):.3f}-{max(rs):.3f}" if len(rs) > 1 else ""
        print(f"{i:<32}{1e3 * e:>12.3f}{1e3 * r:>12.3f}{ratio:>8.3f}{spread}")
    print(
        f"mean ratio {np.mean(ratios):.3f}  max ratio {np.max(ratios):.3f}  (target: max <= "
        f"{TARGET_MAX}, mean <= {TARGET_MEAN})"
    )


if __name__ == "__main__":
    main()
