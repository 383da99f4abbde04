"""The hand carried with the moved part: a generated motion's wrist put on the part's path.

In the dataset the hand and the moved part travel as one: the synthesis turns the wrist pose at
the grasp about the joint axis by the joint's change (revolute), or slides it along the axis
(prismatic), and records the frames of that motion (:mod:`haoi_envs.data.synthesis_motion`).
A generated motion speaks the hand (<g>, <l>, <r>) and the joint (<j>) in separate tokens,
decoded apart, so the wrist drifts off the path that the decoded joint values give the part,
and a hand that drifts off the part stops carrying it.

:func:`follow_part` restores the data's relation: from a chosen frame on, the wrist is the
wrist of that frame carried rigidly with the part by the decoded joint's change, while the
fingers keep their decoded articulation; the joint values are unchanged (``propose`` also
anchors them to the start state and, by default, ends them on the stated amount and holds the
fingers at the grasp: :func:`policies.lm.generated_sequence.anchored_joint`,
:mod:`policies.lm.finger_hold`). :meth:`TokenPolicy.propose
<policies.lm.policy.TokenPolicy.propose>` applies it to generated motions (``follow=False``,
``haoi generate --free-follow`` turn it off); ``benchmarks/bench_lm.py`` reports the physics
check with and without it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from policies.lm.errors import LMInputError


def follow_part(
    rot: np.ndarray,
    trans: np.ndarray,
    obj,
    joint: int,
    q: np.ndarray,
    start: int = 0,
    q_ref: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The wrist carried with the moved part from frame ``start`` on.

    The hand's wrist keypoint is its translation and its rotation turns about it (the MANO-like
    hand's convention), so a rigid motion of the part maps ``(rot, trans)`` directly.

    Args:
        rot: (T, 3) wrist rotation, axis-angle, object frame, rad.
        trans: (T, 3) wrist position, object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (T, J) the object's joint values at each frame (only ``joint`` may change).
        start: the frame whose wrist pose is carried; frames before it are kept.
        q_ref: the moved joint's value the start frame's wrist was placed at (default
            ``q[start, joint]``): given, the start frame itself is carried too, by
            ``q[start, joint] - q_ref`` (a hand decoded against the part at one joint value,
            moved to where the part is).

    Returns:
        ``rot`` (T, 3) and ``trans`` (T, 3), float32, equal to the inputs up to ``start``.

    Raises:
        LMInputError: mismatched lengths or a start outside the frames.
    """
    rot = np.asarray(rot, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    T = len(rot)
    if trans.shape != (T, 3) or rot.shape != (T, 3) or q.ndim != 2 or len(q) != T:
        raise LMInputError(
            "follow_part",
            f"expected rot (T, 3), trans (T, 3) and q (T, J) of one length, got {rot.shape}, "
            f"{trans.shape} and {q.shape}",
        )
    if not 0 <= start < T:
        raise LMInputError("follow_part", f"start frame {start} is outside the {T} frames")
    spec = obj.joints[int(joint)]
    axis = obj.joint_axis_world(int(joint), q[start])
    axis = axis / np.linalg.norm(axis)
    ref = q[start, int(joint)] if q_ref is None else float(q_ref)
    change = q[start:, int(joint)] - ref  # (T - start,)
    new_rot, new_trans = rot.copy(), trans.copy()
    if spec.type == "revolute":
        origin = obj.joint_origin_world(int(joint), q[start])
        turn = Rotation.from_rotvec(change[:, None] * axis[None])
        new_rot[start:] = (turn * Rotation.from_rotvec(rot[start])).as_rotvec()
        new_trans[start:] = origin + turn.apply(trans[start] - origin)
    else:
        new_rot[start:] = rot[start]
        new_trans[start:] = trans[start] + change[:, None] * axis[None]
    return new_rot.astype(np.float32), new_trans.astype(np.float32)
