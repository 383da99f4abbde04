"""The side an instruction names, kept when the grasp is decoded.

The grasp keyframe's <g> token places the wrist relative to the moved part, so for most parts
the left and right grasps use different <g> entries. Trained on next-id likelihood the model
learns little of the side the words name: the grasp's <g> is one target id of a whole
sequence, and which entry of one side is the larger part of its uncertainty. Sampled grasps
then fall on either side whatever the words say (``benchmarks/bench_lm.py``, "named side held",
prints how often).

The decoder therefore reads the side the way it reads the grammar: :func:`side_mask` decodes
every <g> entry once for the object (with the start state's <j> and a probe hand's <l> and
<r>), finds where across the moved part the hand would hold (:func:`hand_location`, the
measure of :func:`policies.lm.evaluation.grasp_side`), and allows only the entries on the
named side at the output's first id (``generate(grasp_mask=...)``). An instruction that names
no side, or a side no entry reaches, leaves the grasp free. A second pass draws again each
output whose own first keyframe holds elsewhere, masked with that keyframe's tokens as the
probe, and keeps the new draw when its first keyframe is on the side
(:func:`policies.lm.decode_rules.generate_with_rules`, with the reach rule's check).
"""

from __future__ import annotations

import numpy as np
import torch

from haoi_envs.errors import check_choice
from policies.lm.constraint import entry_mask, every_entry
from policies.lm.vocab import Vocabulary

SIDES: tuple[str, ...] = ("left", "right", "centre")
"""The locations an instruction can name (the captions' convention)."""
CLOUD_POINTS = 2048
"""Points of the object's cloud the location is measured on."""


def part_surface(obj, part: str, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) surface points of ``part`` (of the object's :data:`CLOUD_POINTS`-point cloud) and
    its (2, 3) axis-aligned bounds at joint values ``q``, object frame, m."""
    k = obj.part_index(part)
    pc = obj.sample_point_cloud(CLOUD_POINTS, q=q, seed=0)
    return pc.points[pc.part_id == k], obj.meshes(q)[k].bounds


def part_locations(obj, part: str, q: np.ndarray) -> set[str]:
    """Where across ``part`` its surface lies at joint values ``q``: the locations
    (:func:`haoi_envs.data.captions.location_of`) of its :func:`part_surface` points, a subset of
    :data:`SIDES` (only ``{"centre"}`` for a part too narrow to have sides)."""
    from haoi_envs.data.captions import location_of

    pts, bounds = part_surface(obj, part, q)
    return {location_of(p, bounds) for p in pts}


def hand_location(centroids: np.ndarray, obj, part: str, q: np.ndarray) -> list[str]:
    """Where across ``part`` each hand holds it: the location of the part's surface point
    nearest each hand centroid.

    Args:
        centroids: (N, 3) hand centroids (mean of the 21 keypoints), object frame, m.
        obj: the articulated object.
        part: the held part's name.
        q: (J,) the object's joint values.

    Returns:
        N of ``"left"``, ``"right"``, ``"centre"``
        (:func:`haoi_envs.data.captions.location_of`).
    """
    from haoi_envs.data.captions import location_of

    pts, bounds = part_surface(obj, part, q)  # (P, 3), (2, 3)
    c = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    d = np.linalg.norm(c[:, None, :] - pts[None], axis=-1)  # (N, P)
    return [location_of(pts[p], bounds) for p in d.argmin(1)]


def side_mask(
    tokenizer,
    vocab: Vocabulary,
    obj,
    joint: int,
    q0: np.ndarray,
    side: str | None,
    probe: torch.Tensor,
) -> torch.Tensor | None:
    """The <g> ids of the grasp keyframe whose hand holds the part on ``side``.

    Args:
        tokenizer: the frozen :class:`~policies.tokenizer.Tokenizer`.
        vocab: the language model's vocabulary.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.
        side: the side the instruction names (``None``: no constraint).
        probe: (columns,) the tokens of a frame at the start state; its <j> places the part
            and its other columns complete each decoded <g>.

    Returns:
        (V,) bool over the vocabulary, ``True`` at the allowed <g> ids; ``None`` when ``side``
        is ``None``, the tokenizer has no <g>, or no <g> entry reaches the side.
    """
    if side is None or "g" not in vocab.token_names:
        return None
    check_choice("side", side, SIDES)
    col = vocab.token_names.index("g")
    n = vocab.codebook_size
    rows = every_entry(probe, col, n)
    with torch.no_grad():
        kp = tokenizer.decode(rows, obj, joint=joint).keypoints.numpy()  # (n, 21, 3)
    where = hand_location(kp.mean(1), obj, obj.joints[joint].part, q0)
    ok = np.asarray([w == side for w in where])
    if not ok.any():
        return None
    return entry_mask(vocab, col, ok)
