"""Rollout videos of an imitation policy: one success and one failure per category."""

from __future__ import annotations

import os
from pathlib import Path

from haoi_envs import demo_format as fmt
from haoi_envs.demo_format import EpisodeSpec
from haoi_envs.video import write_video
from policies.imitation.observations import check_same_mode
from policies.imitation.rollout import policy_action


def record_episode(
    policy, spec: EpisodeSpec, path: str | os.PathLike, size: int = 320
) -> tuple[Path, bool]:
    """Runs the policy (mean actions) from the spec's start, rendering every step.

    Returns:
        The MP4 (at the env's control rate) and whether the episode succeeded.
    """
    env = fmt.make_env(spec, render_mode="rgb_array", width=size, height=size)
    try:
        check_same_mode(policy.observation_space, env.observation_space, spec.env_id)
        obs, _ = fmt.reset_to(env, spec)
        frames, success = [env.render()], False
        while True:
            obs, _, term, trunc, info = env.step(policy_action(policy, obs))
            frames.append(env.render())
            success = success or bool(info["success"])
            if term or trunc:
                break
        for _ in range(10):  # hold the last frame a little
            frames.append(frames[-1])
        fps = float(env.unwrapped.metadata.get("render_fps", 25))
    finally:
        env.close()
    return Path(write_video(path, frames, fps)), success
