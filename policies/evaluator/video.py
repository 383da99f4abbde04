"""The report's grid video: test sequences (rows) as each method moved them (columns)."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np

from policies.evaluator.motions import MotionSet, motion_object

MAX_FPS = 30


def _record(motions: MotionSet, i: int, num_joints: int, stride: int, dt: float, label: str):
    from policies.evaluator.physics import motion_sequence
    from policies.lm.sequences import upsample

    seq = motion_sequence(motions, i, num_joints, stride, dt)
    kp = motions.keypoints[i]
    rot, pose, trans, shape = motions.hand_params(i)
    _, _, _, extra = upsample(rot, pose, trans, {"kp": kp}, stride)
    key = motions.object_keys[i]
    return SimpleNamespace(
        category=key[0],
        instance=int(key[1]),
        variant=key[2] or None,
        hand_shape=shape,
        object_q=seq["object_q"],
        keypoints=extra["kp"],
        hand_qpos=seq["hand_qpos"],
        num_frames=len(seq["hand_qpos"]),
        caption=label,
        instruction=motions.instruction[i],
    )


def sample_grid(
    path: str | os.PathLike,
    rows: dict[str, MotionSet],
    idx: np.ndarray,
    timesteps: np.ndarray,
    stride: int,
    width: int = 240,
) -> str:
    """Renders motions ``idx`` of every method side by side and writes an MP4 or GIF.

    Args:
        path: the video file (``.mp4`` or ``.gif``).
        rows: method name -> its motions (with hand parameters), in the same order.
        idx: (M,) motions shown, one grid row each.
        timesteps: (M,) source seconds per frame of each.
        stride: source frames per keyframe.
        width: panel width, pixels.

    Returns:
        The path written.
    """
    from haoi_envs.data.replay import replay_frames, write_video

    grid_rows = []
    for i, dt in zip(idx, timesteps, strict=True):
        key = next(iter(rows.values())).object_keys[i]
        nj = motion_object(tuple(key)).num_joints
        panels = [
            replay_frames(_record(m, int(i), nj, stride, float(dt), name), width=width)
            for name, m in rows.items()
        ]
        grid_rows.append(panels)
    T = max(p.shape[0] for r in grid_rows for p in r)

    def pad(p: np.ndarray) -> np.ndarray:
        return np.concatenate([p, np.repeat(p[-1:], T - len(p), 0)]) if len(p) < T else p

    frames = np.concatenate(
        [np.concatenate([pad(p) for p in r], axis=2) for r in grid_rows], axis=1
    )
    fps = min(MAX_FPS, max(1, round(1.0 / float(np.mean(timesteps)))))
    return write_video(path, frames, fps=fps)
