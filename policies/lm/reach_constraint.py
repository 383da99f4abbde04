"""The grasp keyframe within reach of the moved part.

In the dataset the first keyframe is the grasp: on the version-2 build's test split a fingertip
of every real first keyframe, decoded from its tokens, lies within 15.3 mm of the moved part's
surface (35 sequences, 5 per category). Generated first keyframes often do not (12 of 35 samples
had every fingertip more than 15 mm away; 2 of those 12 passed the physics check, against 11 of
the other 23). The decoder reads this the way it reads the named side
(:mod:`policies.lm.side_constraint`): an output whose own first keyframe holds no fingertip
within :data:`REACH_M` of the part is drawn again with its <g> restricted to the entries that,
with that keyframe's other tokens, bring one there (:func:`reach_ok`, used by
:func:`policies.lm.decode_rules.generate_with_rules`).
"""

from __future__ import annotations

import numpy as np

from haoi_envs.constants import FINGERTIP_KEYPOINTS

REACH_M = 0.015
"""How near the moved part's surface a fingertip of the grasp keyframe must be, m."""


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
