"""The fingers held at the grasp: a carried generated motion keeps its grasp's articulation.

In the dataset the fingers close on the part once, at the grasp, and their position targets stay
put while the part is moved (:mod:`haoi_envs.data.synthesis_motion`): the recorded finger joints
change only by what the load bends them, a mean over the 45 finger values of the largest
change from the grasp frame of about 0.007 rad on held-out sequences. A generated motion speaks
every keyframe's fingers in its own <l> and <r> tokens, each sampled, so a sampled motion's
fingers wander (about 0.03 rad by the same measure, up to 0.12 rad): a finger that opens during
the motion lets the part go, one that closes shoves it.

:func:`hold_fingers` gives a carried motion the data's grip: from the grasp frame on, every
frame's fingers are the grasp frame's. :meth:`TokenPolicy.propose
<policies.lm.policy.TokenPolicy.propose>` applies it to generated motions whose wrist is carried
with the part (``keep_fingers=False``, ``haoi generate --free-fingers`` keep every keyframe's
fingers as decoded); the tokens, the wrist and the joint values are unchanged.
"""

from __future__ import annotations

import numpy as np

from policies.lm.errors import LMInputError


def hold_fingers(pose: np.ndarray, start: int = 0) -> np.ndarray:
    """The finger pose held at frame ``start`` from there on.

    Args:
        pose: (T, 45) finger pose, axis-angle per finger joint, rad.
        start: the grasp frame; frames before it are kept.

    Returns:
        (T, 45) float32, equal to ``pose`` before ``start`` and to ``pose[start]`` from it on.

    Raises:
        LMInputError: a pose that is not (T, 45), or a start outside the frames.
    """
    pose = np.asarray(pose, dtype=np.float32)
    if pose.ndim != 2 or pose.shape[1] != 45:
        raise LMInputError("hold_fingers", f"expected a (T, 45) finger pose, got {pose.shape}")
    if not 0 <= start < len(pose):
        raise LMInputError("hold_fingers", f"start frame {start} is outside the {len(pose)} frames")
    out = pose.copy()
    out[start:] = pose[start]
    return out
