"""How long a decoded motion takes: the synthesis' timing rule, applied to the decoded motion.

Every HAOI-Lang sequence has the same number of frames, over a duration that depends on its
motion: the synthesis moves the grasp point along its path (an arc about the joint's axis, or the
slide) at a reference speed, clipped to a shortest and a longest manipulation, then holds
(:func:`haoi_envs.data.synthesis_motion.path_duration`, :class:`~haoi_envs.data.synthesis.
SynthesisConfig`: 0.25 m/s, 0.8-2.5 s, a 0.3 s hold). A box lid turned by 2.1 rad at a 30 cm
grasp takes the longest, 2.5 s, and the hold: 2.8 s; a temple folded by 0.3 rad, the shortest
and the hold: 1.1 s. The tokens carry the frames but not their period, so a decoded sequence
gets its period from the same rule: the grasp point is where the fingertips touch the moved part
at the first frame (:func:`grasp_points`), the span the decoded joint's change, and the
sequence's frames cover that manipulation and the hold. Without it every generated motion ran at
one fixed period (the first training sequence's), up to 2.5 times faster than the real motion of
the same task.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.constants import FINGERTIP_KEYPOINTS

GRASP_REACH = 0.02
"""Fingertips within this distance of the moved part (m) make the grasp point."""


def grasp_points(keypoints: np.ndarray, obj, joint: int, q: np.ndarray) -> np.ndarray:
    """(N, 3) where each hand touches the moved part: the mean of its fingertips within
    :data:`GRASP_REACH` of the part (its nearest fingertip if none is), object frame, m.

    Args:
        keypoints: (N, 21, 3) hands' keypoints, object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (J,) the object's joint values.
    """
    tips = np.asarray(keypoints, dtype=np.float64)[:, list(FINGERTIP_KEYPOINTS)]  # (N, 5, 3)
    n = len(tips)
    part = obj.part_index(obj.joints[int(joint)].part)
    d = obj.part_signed_distances(tips.reshape(-1, 3), q)[part].reshape(n, -1)
    near = d <= GRASP_REACH
    near[np.arange(n), d.argmin(1)] |= ~near.any(1)
    return (tips * near[..., None]).sum(1) / near.sum(1, keepdims=True)


def decoded_timestep(
    keypoints: np.ndarray, object_q: np.ndarray, obj, joint: int, config=None
) -> float:
    """Seconds between the frames of a decoded sequence, from the synthesis' timing rule.

    Args:
        keypoints: (T, 21, 3) hand keypoints, object frame, m (T >= 2).
        object_q: (T, J) the object's joint values, rad or m.
        obj: the articulated object.
        joint: the moved joint.
        config: the synthesis settings (:class:`haoi_envs.data.synthesis.SynthesisConfig`;
            None: the defaults, those of ``haoi data build``).

    Returns:
        ``(duration + hold) / (T - 1)``, s.
    """
    from haoi_envs.data.synthesis import SynthesisConfig
    from haoi_envs.data.synthesis_motion import path_duration

    cfg = config or SynthesisConfig()
    kp = np.asarray(keypoints, dtype=np.float64)
    q = np.asarray(object_q, dtype=np.float64)
    j = int(joint)
    spec = obj.joints[j]
    span = float(q[-1, j] - q[0, j])
    axis = obj.joint_axis_world(j, q[0])
    axis = axis / np.linalg.norm(axis)
    origin = obj.joint_origin_world(j, q[0])
    point = grasp_points(kp[:1], obj, j, q[0])[0]
    duration = path_duration(spec.type, axis, origin, point, span, cfg)
    return (duration + cfg.hold_s) / max(len(kp) - 1, 1)
