"""The grasp keyframe within reach of the moved part.

In the dataset the first keyframe is the grasp: a fingertip of a real first keyframe, decoded
from its tokens, lies within about 15 mm of the moved part's surface, and a generated first
keyframe whose fingertips all lie farther rarely moves the part under physics (the README's
language-model section has the counts, from ``benchmarks/bench_lm.py``). The decoder reads this
the way it reads the named side (:mod:`policies.lm.side_constraint`): an output whose own first
keyframe holds no fingertip within :data:`REACH_M` of the part is drawn again with its <g>
restricted to the entries that, with that keyframe's other tokens, bring one there
(:func:`reach_ok`, used by :func:`policies.lm.decode_rules.generate_with_rules`).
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
