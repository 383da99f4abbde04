"""The grasp keyframe within reach of the moved part.

In the dataset the first keyframe is the grasp: a fingertip of a real first keyframe, decoded
from its tokens, lies within about 15 mm of the moved part's surface, and a generated first
keyframe whose fingertips all lie farther rarely moves the part under physics (the README's
language-model section has the counts, from ``benchmarks/bench_lm.py``). The decoder reads this
the way it reads the named side (:mod:`policies.lm.side_constraint`): an output whose own first
keyframe holds no fingertip within :data:`REACH_M` of the part is drawn again with its <g>
restricted to the entries that, with that keyframe's other tokens, bring one there
(:func:`reach_ok`, used by :func:`policies.lm.decode_rules.generate_with_rules`).

A fingertip near the part is not enough when it sits on the side the part moves toward: the
hand is carried along the part's planned path (:mod:`policies.lm.follow_part`), while under
physics the part moves only when pushed, so a hand on that side leaves it behind. The grasp
keyframe must also hold a hand keypoint within reach on the pushing side, where the part's
surface moves away from the hand as the joint goes the instruction's way (or, where the words
leave it open, the output's own decoded way: :func:`policies.lm.decode_rules.motion_ways`);
:func:`push_ok`, and the README's language-model section has the counts.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.constants import FINGERTIP_KEYPOINTS

REACH_M = 0.015
"""How near the moved part's surface a fingertip of the grasp keyframe must be, m."""
PUSH_COS = -0.3
"""A keypoint is on the pushing side when the cosine between the part's outward normal at the
nearest surface point and that point's velocity (the joint moving the asked way) is below this."""
NORMAL_STEP_M = 1e-4
"""Central-difference step of the signed distance's gradient (the surface normal), m."""


def fingertip_distances(keypoints: np.ndarray, obj, part: str, q: np.ndarray) -> np.ndarray:
    """(N,) the nearest fingertip's signed distance to ``part`` (negative inside), m.

    Args:
        keypoints: (N, 21, 3) hand keypoints, object frame, m.
        obj: the articulated object.
        part: the part's name.
        q: (J,) the object's joint values.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    tips = kp[:, list(FINGERTIP_KEYPOINTS)].reshape(-1, 3)  # (N * 5, 3)
    d = obj.part_signed_distances(tips, q)[obj.part_index(part)]
    return d.reshape(len(kp), len(FINGERTIP_KEYPOINTS)).min(1)


def reach_ok(keypoints: np.ndarray, obj, part: str, q: np.ndarray, reach: float = REACH_M):
    """(N,) bool: a fingertip of each hand lies within ``reach`` m of ``part``."""
    return fingertip_distances(keypoints, obj, part, q) <= reach


def pushing_side(points: np.ndarray, obj, joint: int, q: np.ndarray, sign):
    """Where points lie about the moved part, and which of them push it the asked way.

    A point pushes when the part's surface nearest it moves away from it as the joint turns
    (or slides) the asked way, so a hand carried along the part's path presses into it:
    :data:`PUSH_COS` bounds the cosine between the outward normal there and the surface
    point's velocity.

    Args:
        points: (P, 3) object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (J,) the object's joint values.
        sign: +1 when the joint's value is to grow, -1 when it is to shrink; a scalar, or
            (P,) one per point.

    Returns:
        ``d`` (P,) signed distances to the part, m (negative inside); ``normal`` (P, 3) its
        outward unit normals at the nearest surface points; ``pushing`` (P,) bool.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    spec = obj.joints[int(joint)]
    part = obj.part_index(spec.part)
    d = obj.part_signed_distances(pts, q)[part]
    grad = np.empty_like(pts)
    for a in range(3):
        step = np.zeros(3)
        step[a] = NORMAL_STEP_M
        ahead = obj.part_signed_distances(pts + step, q)[part]
        behind = obj.part_signed_distances(pts - step, q)[part]
        grad[:, a] = (ahead - behind) / (2 * NORMAL_STEP_M)
    normal = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
    surface = pts - d[:, None] * normal
    axis = obj.joint_axis_world(int(joint), q)
    axis = axis / np.linalg.norm(axis)
    if spec.type == "revolute":
        vel = np.cross(axis, surface - obj.joint_origin_world(int(joint), q))
    else:
        vel = np.broadcast_to(axis, surface.shape)
    ways = np.broadcast_to(np.sign(np.asarray(sign, dtype=np.float64)), (len(pts),))
    vel = ways[:, None] * vel
    speed = np.linalg.norm(vel, axis=1)
    cos = np.einsum("ij,ij->i", normal, vel) / np.maximum(speed, 1e-12)
    return d, normal, (cos < PUSH_COS) & (speed > 0)


def pushing_distances(keypoints: np.ndarray, obj, joint: int, q: np.ndarray, sign) -> np.ndarray:
    """(N,) the nearest keypoint on the moved part's pushing side: its signed distance to the
    part, m (``inf`` when no keypoint lies on that side; :func:`pushing_side`).

    Args:
        keypoints: (N, 21, 3) hand keypoints, object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (J,) the object's joint values.
        sign: +1 when the joint's value is to grow, -1 when it is to shrink; a scalar, or
            (N,) one per hand.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    ways = np.broadcast_to(np.asarray(sign, dtype=np.float64), (len(kp),))
    d, _, pushing = pushing_side(kp.reshape(-1, 3), obj, joint, q, np.repeat(ways, kp.shape[1]))
    return np.where(pushing, d, np.inf).reshape(len(kp), -1).min(1)


def push_ok(
    keypoints: np.ndarray, obj, joint: int, q: np.ndarray, sign, reach: float = REACH_M
) -> np.ndarray:
    """(N,) bool: a keypoint of each hand lies within ``reach`` m of the moved part on its
    pushing side (:func:`pushing_distances`)."""
    return pushing_distances(keypoints, obj, joint, q, sign) <= reach
