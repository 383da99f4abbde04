"""Rendering a generated sequence with its object (MP4 or GIF), as ``haoi data show`` does."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np


def render_generated(
    seq, path: str | os.PathLike, title: str = "", width: int = 480, fps: int | None = None
) -> str:
    """Renders a :class:`~policies.lm.policy.GeneratedSequence` to ``path``; returns the path.

    Args:
        seq: the sequence.
        path: ``.mp4`` or ``.gif``.
        title: the caption drawn under the frames (default: the instruction).
        width: image width, pixels.
        fps: frames per second (default: the sequence's own rate).
    """
    from haoi_envs.data.replay import replay_frames, write_video

    a, m = seq.arrays, seq.meta
    record = SimpleNamespace(
        category=m["category"],
        instance=int(m["instance"]),
        variant=m["variant"],
        hand_shape=a["hand_shape"],
        object_q=a["object_q"],
        keypoints=a["keypoints"],
        hand_qpos=a["hand_qpos"],
        num_frames=len(a["hand_qpos"]),
        caption=title or m["instruction"],
        instruction=f"generated ({m['lm_task']})",
    )
    frames = replay_frames(record, width=width)
    rate = fps or max(1, round(1.0 / float(m["timestep"])))
    return write_video(path, np.asarray(frames), fps=min(rate, 50))
