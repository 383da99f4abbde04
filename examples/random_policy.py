"""Make a registered environment and run a random policy in it.

Run: ``python examples/random_policy.py --env haoi_envs/Laptop-MANO-v0 --steps 100``
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import haoi_envs  # noqa: F401  (registers the environment ids)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--env", default="haoi_envs/Laptop-MANO-v0")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    env = gym.make(args.env)
    obs, info = env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    print(f"{args.env}: obs {obs.shape}, action {env.action_space.shape}")
    print(f"task: {info['instruction']}")
    ret = 0.0
    for t in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        ret += reward
        if terminated or truncated:
            print(f"episode ended at step {t + 1}")
            obs, info = env.reset()
    print(f"return {ret:.2f}, joint error {info['joint_error']:.3f}, success {info['success']}")
    print("reward parts:", {k: round(v, 3) for k, v in info.items() if k.startswith("reward_")})
    assert np.isfinite(obs).all()
    env.close()


if __name__ == "__main__":
    main()
