"""Rendering a generated sequence with its object (MP4 or GIF), as ``haoi data show`` does."""

from __future__ import annotations

import os
from types import SimpleNamespace
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from haoi_envs.data.schema import SequenceRecord


def generated_frames(
    seq, width: int = 480, height: int | None = None, caption: str | None = None
) -> np.ndarray:
    """(T, H, W, 3) uint8 frames of a :class:`~policies.lm.policy.GeneratedSequence` replayed
    kinematically with its object (:func:`haoi_envs.data.replay.replay_frames`).

    Args:
        seq: the sequence.
        width: image width, pixels.
        height: image height, pixels (default: 3/4 of the width).
        caption: text of a band below the scene (``""``: the instruction; ``None``: no band).
    """
    from haoi_envs.data.replay import replay_frames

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
        caption=caption or m["instruction"],
        instruction=f"generated ({m['lm_task']})",
    )
    # replay_frames reads only these fields of a SequenceRecord
    return replay_frames(
        cast("SequenceRecord", record), width=width, height=height, caption=caption is not None
    )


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
    from haoi_envs.data.replay import write_video

    frames = generated_frames(seq, width=width, caption=title)
    rate = fps or max(1, round(1.0 / float(seq.meta["timestep"])))
    return write_video(path, np.asarray(frames), fps=min(rate, 50))
