"""Rollout videos of an imitation policy: one success and one failure per category."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.demo_format import EpisodeSpec
from policies.imitation.rollout import policy_action


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Writes (H, W, 3) uint8 frames as an H.264 MP4, atomically (temporary file, rename)."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.mp4")
    try:
        with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=8) as w:
            for f in frames:
                # imageio's stub types Writer.__enter__ as returning the base class
                w.append_data(f)  # type: ignore[attr-defined]
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def record_episode(
    policy, spec: EpisodeSpec, path: str | os.PathLike, size: int = 320
) -> tuple[Path, bool]:
    """Runs the policy (mean actions) from the spec's start, rendering every step.

    Returns:
        The MP4 (at the env's control rate) and whether the episode succeeded.
    """
    env = fmt.make_env(spec, render_mode="rgb_array", width=size, height=size)
    try:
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
    return write_mp4(path, frames, fps), success
