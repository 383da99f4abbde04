"""A completion joined to its known frames: the generated part continues the given motion.

A prediction or an interpolation is given real frames (the context) and speaks only the missing
ones, in tokens; decoded, its first generated frame starts from the tokens' version of the last
known frame, not from the frame itself, and an interpolation's gap does not end where the known
suffix begins (the tokenizer's reconstruction error, and the model's). :func:`join_known` joins
each run of generated keyframes to the known ones around it, on the hand's parameters:

* the known keyframes are the context's own;
* the moved joint's decoded values in a run are shifted to start from the known value before
  it, and blended to meet the known value after it (interpolation);
* from the known keyframe before a run, the wrist is that keyframe's wrist carried with the
  moved part by the decoded joint's change (:func:`policies.lm.follow_part.follow_part`), as in
  the dataset's motions;
* the fingers are the decoded ones plus the difference between the known and the decoded
  articulation at that keyframe;
* where a known keyframe follows the run (interpolation), the remaining difference there
  (wrist position, wrist rotation, fingers) is blended in linearly over the run, so the run
  meets it.

:meth:`TokenPolicy.propose <policies.lm.policy.TokenPolicy.propose>` joins completions whose
context is given as frames (``follow=False`` keeps them as decoded); the evaluator's token-model
rows join theirs to the real test frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from policies.lm.errors import LMInputError
from policies.lm.follow_part import follow_part


@dataclass(frozen=True)
class KnownFrames:
    """A completion's known keyframes as hand parameters.

    Attributes:
        rot: (K, 3) wrist rotation, axis-angle, rad (rows of unknown keyframes are ignored).
        pose: (K, 45) finger articulation, axis-angle per joint, rad.
        trans: (K, 3) wrist position, m.
        known: (K,) bool, the keyframes given.
        value: (K,) the moved joint's value at each keyframe, rad or m; ``None``: unknown
            (the decoded values are kept).
    """

    rot: np.ndarray
    pose: np.ndarray
    trans: np.ndarray
    known: np.ndarray
    value: np.ndarray | None = None


def generated_runs(known: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, end), ...]`` each maximal run of generated (not known) keyframes."""
    k = np.asarray(known, dtype=bool)
    runs, s = [], None
    for t, given in enumerate(k):
        if not given and s is None:
            s = t
        if given and s is not None:
            runs.append((s, t))
            s = None
    if s is not None:
        runs.append((s, len(k)))
    return runs


def join_known(
    rot: np.ndarray,
    pose: np.ndarray,
    trans: np.ndarray,
    q: np.ndarray,
    obj,
    joint: int,
    frames: KnownFrames,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decoded keyframes joined to the known ones (see the module docstring).

    Args:
        rot: (K, 3) decoded wrist rotation, axis-angle, rad.
        pose: (K, 45) decoded finger articulation, rad.
        trans: (K, 3) decoded wrist position, m.
        q: (K, J) the object's joint values at each keyframe (the decoded joint's).
        obj: the articulated object.
        joint: the moved joint.
        frames: the known keyframes.

    Returns:
        ``rot``, ``pose``, ``trans`` (float32) and the moved joint's (K,) values (float64):
        the known keyframes' own values, and the generated runs joined to them. A run with no
        known keyframe before it is kept as decoded.

    Raises:
        LMInputError: arrays of other lengths than the known frames'.
    """
    K = len(frames.known)
    arrays = (rot, pose, trans, q, frames.rot, frames.pose, frames.trans)
    if any(len(a) != K for a in arrays):
        raise LMInputError(
            "context",
            f"the known frames have {K} keyframes, the decoded ones {[len(a) for a in arrays[:4]]}",
        )
    dec_pose = np.asarray(pose, dtype=np.float64)
    out_rot = np.array(rot, dtype=np.float64)
    out_pose = dec_pose.copy()
    out_trans = np.array(trans, dtype=np.float64)
    given = np.asarray(frames.known, dtype=bool)
    out_rot[given] = np.asarray(frames.rot, dtype=np.float64)[given]
    out_pose[given] = np.asarray(frames.pose, dtype=np.float64)[given]
    out_trans[given] = np.asarray(frames.trans, dtype=np.float64)[given]
    q = np.array(q, dtype=np.float64)
    dec_v = q[:, joint].copy()
    if frames.value is not None:
        q[given, joint] = np.asarray(frames.value, dtype=np.float64)[given]
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    for s, e in generated_runs(given):
        if s == 0:
            continue
        a = s - 1
        stop = min(e + 1, K)  # carry through the known keyframe after the run, to meet it
        w = (np.arange(a, stop) - a) / max(e - a, 1)  # 0 at the anchor, 1 at the keyframe after
        v0 = q[a, joint] - dec_v[a]
        v1 = q[e, joint] - dec_v[e] if e < K else v0
        run_v = np.clip(dec_v[a:stop] + (1 - w) * v0 + w * v1, lo, hi)
        q[s:e, joint] = run_v[1 : 1 + e - s]
        c_rot, c_trans = follow_part(out_rot[a:stop], out_trans[a:stop], obj, joint, q[a:stop])
        d0 = out_pose[a] - dec_pose[a]
        d1 = out_pose[e] - dec_pose[e] if e < K else d0
        fingers = dec_pose[a:stop] + (1 - w)[:, None] * d0 + w[:, None] * d1
        if e < K:  # meet the known keyframe after the run
            miss = Rotation.from_rotvec(out_rot[e]) * Rotation.from_rotvec(c_rot[-1]).inv()
            ramp = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), miss]))(w)
            c_rot = (ramp * Rotation.from_rotvec(c_rot)).as_rotvec()
            c_trans = c_trans + w[:, None] * (out_trans[e] - c_trans[-1])
        run = slice(s, e)
        out_rot[run] = c_rot[1 : 1 + e - s]
        out_trans[run] = c_trans[1 : 1 + e - s]
        out_pose[run] = fingers[1 : 1 + e - s]
    return (
        out_rot.astype(np.float32),
        out_pose.astype(np.float32),
        out_trans.astype(np.float32),
        q[:, joint],
    )
