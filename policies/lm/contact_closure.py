"""The grasp brought onto the moved part: a generated hand's gap on the pushing side closed.

A generated grasp keyframe decodes to within about a centimetre of where its tokens put it (the
tokenizer's keypoint error), so a hand the reach rule puts near the part
(:mod:`policies.lm.reach_constraint`) may float a few millimetres off it. The hand is then
carried rigidly along the part's planned path (:mod:`policies.lm.follow_part`), so such a gap
never closes: under physics, where the part moves only when pushed, the hand travels beside the
part and the part stays. A real grasp of the dataset touches the part (its nearest skin point
lies within about a millimetre of the surface; the synthesis validates each sequence through
contact).

:func:`closing_shift` moves the hand, whole, along the part's outward normal at its nearest
pushing-side skin point (a hand vertex whose nearest part surface moves away from it as the
joint goes the motion's way: :func:`policies.lm.reach_constraint.pushing_side`) until that
point lies :data:`PRESS_M` inside the part. It leaves the hand alone when that point already
lies there or deeper (to :data:`TOUCH_TOL_M`), when the gap is wider than :data:`MAX_GAP_M`
(not a grasp of that part), when no vertex lies on the pushing side, and when the move would
put any skin point deeper than :data:`MAX_DEPTH_M` into a part (and deeper than the deepest
already lay).
:func:`close_contact_gap` applies it to a carried generated motion.

Measured by ``benchmarks/bench_lm.py`` (physics rows; the README's language-model section):
pressing deeper, or also pulling a penetrating hand out to the surface, moves fewer parts.
"""

from __future__ import annotations

import numpy as np
import torch

from policies.lm.reach_constraint import pushing_side

PRESS_M = 0.0
"""How far inside the moved part the nearest pushing skin point is put, m (0: touching)."""
MAX_GAP_M = 0.02
"""Gaps wider than this are left open (the hand is not holding that part), m."""
MAX_DEPTH_M = 0.002
"""No skin point may end deeper than this inside any part after the move (unless it was
already), m."""
TOUCH_TOL_M = 1e-4
"""A gap this small counts as touching already, m."""


def closing_shift(
    vertices: np.ndarray,
    obj,
    joint: int,
    q: np.ndarray,
    sign: float,
    press: float = PRESS_M,
    max_gap: float = MAX_GAP_M,
    max_depth: float = MAX_DEPTH_M,
) -> np.ndarray:
    """(3,) the translation that brings a hand onto the moved part's pushing side, m, object
    frame (zeros where the hand is left alone; see the module's docstring).

    Args:
        vertices: (V, 3) the hand's skin, object frame, m.
        obj: the articulated object.
        joint: the moved joint.
        q: (J,) the object's joint values.
        sign: +1 when the joint's value grows along the motion, -1 when it shrinks, 0: no
            motion (the hand is left alone).
        press: depth the nearest pushing point is put at, m.
        max_gap: wider gaps are left open, m.
        max_depth: the deepest any skin point may end inside any part (unless it already lay
            deeper), m.
    """
    pts = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(q, dtype=np.float64)
    zero = np.zeros(3)
    if sign == 0:
        return zero
    d, normal, pushing = pushing_side(pts, obj, joint, q, sign)
    if not pushing.any():
        return zero
    k = int(np.flatnonzero(pushing)[np.argmin(d[pushing])])
    gap = float(d[k])
    if gap > max_gap or gap + press <= TOUCH_TOL_M:
        return zero
    shift = -(gap + press) * normal[k]
    before = obj.part_signed_distances(pts, q).min()
    after = obj.part_signed_distances(pts + shift, q).min()
    if after < min(-max_depth, before):
        return zero
    return shift


def close_contact_gap(
    rot: np.ndarray,
    pose: np.ndarray,
    trans: np.ndarray,
    hand,
    obj,
    joint: int,
    q: np.ndarray,
    frame: int,
    shape=None,
    device: str | torch.device = "cpu",
) -> tuple[np.ndarray, np.ndarray]:
    """A carried motion's hand moved onto the part from ``frame`` on (:func:`closing_shift` at
    that frame, carried with the part as :func:`policies.lm.follow_part.follow_part` carries
    the wrist).

    Args:
        rot: (T, 3) wrist rotation, axis-angle, object frame, rad; carried with the part from
            ``frame`` on.
        pose: (T, 45) finger articulation, rad.
        trans: (T, 3) wrist position, object frame, m.
        hand: the MANO-like hand model (``vertices`` (1, 778, 3) from ``hand(rot, pose, trans,
            shape)``).
        obj: the articulated object.
        joint: the moved joint.
        q: (T, J) the object's joint values at each frame.
        frame: the grasp frame.
        shape: (10,) hand shape (default: the mean hand).
        device: where the hand model runs.

    Returns:
        ``rot`` (T, 3) and ``trans`` (T, 3), float32; the inputs where the hand is left alone.
    """
    from policies.lm.follow_part import follow_part

    f = int(frame)
    q = np.asarray(q, dtype=np.float64)
    way = float(np.sign(q[-1, joint] - q[f, joint]))
    sh = None if shape is None else torch.as_tensor(shape, dtype=torch.float32)[None].to(device)
    with torch.no_grad():
        verts = hand(
            torch.as_tensor(rot[f : f + 1], dtype=torch.float32).to(device),
            torch.as_tensor(pose[f : f + 1], dtype=torch.float32).to(device),
            torch.as_tensor(trans[f : f + 1], dtype=torch.float32).to(device),
            sh,
        ).vertices[0]
    shift = closing_shift(verts.cpu().numpy(), obj, joint, q[f], way)
    if not np.any(shift):
        return np.asarray(rot, np.float32), np.asarray(trans, np.float32)
    moved = np.asarray(trans, dtype=np.float64).copy()
    moved[f] += shift
    return follow_part(rot, moved, obj, joint, q, f)
