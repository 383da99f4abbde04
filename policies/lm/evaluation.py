"""Held-out measures of the language model and the baselines it must beat.

* :func:`displacement_errors`: ADE and FDE of hand keypoints and of the wrist, mm;
* :class:`InstructionRetrieval`: the nearest training sequence of the same category by the pooled
  sentence embedding of its instruction (plain, or moved to continue from the known frames);
* :func:`hold_last`, :func:`linear_gap`: the last known frame held, and the gap filled linearly;
* :func:`grasp_side`: where across the moved part a hand holds it (left / right / centre).

All compare keypoints at the model's keyframes (:mod:`policies.lm.sequences`), object frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.lm.corpus import Corpus
from policies.lm.text_encoder import SentenceEncoder


@dataclass(frozen=True)
class Displacement:
    """Displacement errors of predicted frames, mm.

    Attributes:
        ade: mean keypoint distance over the predicted frames.
        fde: mean keypoint distance at the last predicted frame.
        wrist_ade: mean wrist distance over the predicted frames.
        wrist_fde: wrist distance at the last predicted frame.
    """

    ade: float
    fde: float
    wrist_ade: float
    wrist_fde: float


def displacement_errors(pred: np.ndarray, real: np.ndarray) -> Displacement:
    """ADE/FDE of (M, 21, 3) predicted keypoints against the real ones, m in, mm out."""
    d = np.linalg.norm(np.asarray(pred, np.float64) - np.asarray(real, np.float64), axis=-1)
    return Displacement(
        1000 * float(d.mean()),
        1000 * float(d[-1].mean()),
        1000 * float(d[:, 0].mean()),
        1000 * float(d[-1, 0]),
    )


def mean_displacement(rows: list[Displacement]) -> Displacement:
    """The mean of per-sequence errors."""
    return Displacement(
        *(
            float(np.mean([getattr(r, f) for r in rows]))
            for f in ("ade", "fde", "wrist_ade", "wrist_fde")
        )
    )


def hold_last(real: np.ndarray, known_last: int, frames: np.ndarray) -> np.ndarray:
    """The keyframe ``known_last`` held over ``frames``: (M, 21, 3)."""
    return np.repeat(real[known_last][None], len(frames), 0)


def linear_gap(real: np.ndarray, a: int, b: int) -> np.ndarray:
    """Keyframes a .. b-1 filled linearly between the known frames a-1 and b: (b - a, 21, 3)."""
    w = (np.arange(a, b) - (a - 1)) / (b - (a - 1))
    return (1 - w)[:, None, None] * real[a - 1] + w[:, None, None] * real[b]


class InstructionRetrieval:
    """Nearest-neighbour retrieval of a training sequence by its instruction.

    Args:
        train: the training corpus.
        encoder: the sentence encoder (its states are mean-pooled and normalised).
    """

    def __init__(self, train: Corpus, encoder: SentenceEncoder):
        self.train = train
        self.encoder = encoder
        self.emb = self.embed(train.instruction)
        self.category = np.asarray(train.category)

    def embed(self, texts: list[str]) -> np.ndarray:
        """(N, 384) unit sentence embeddings (mean of the token states)."""
        out = []
        for i in range(0, len(texts), 256):
            s, m = self.encoder.encode(list(texts[i : i + 256]))
            v = (s * m[..., None]).sum(1) / m.sum(1, keepdim=True).clamp(min=1)
            v = v / v.norm(dim=-1, keepdim=True).clamp(min=1e-9)
            out.append(v.numpy())
        return np.concatenate(out)

    def nearest(self, text: str, category: str) -> int:
        """Index in the training corpus of the nearest sequence of ``category``."""
        q = self.embed([text])[0]
        sims = self.emb @ q
        sims[self.category != category] = -np.inf
        return int(np.argmax(sims))

    def keypoints(self, i: int, K: int) -> np.ndarray:
        """(K, 21, 3) keyframe keypoints of training sequence i (its last frame repeated if
        shorter)."""
        n = int(self.train.lengths[i])
        idx = np.minimum(np.arange(K), n - 1)
        return self.train.keypoints[i, idx]


def aligned(
    retrieved: np.ndarray, real: np.ndarray, anchor_frames: list[int], frames: np.ndarray
) -> np.ndarray:
    """Retrieved keyframes moved so their wrist meets the real wrist at the known frames.

    Args:
        retrieved: (K, 21, 3) the retrieved sequence.
        real: (K, 21, 3) the real sequence (only ``anchor_frames`` are read).
        anchor_frames: one known frame (prediction: the last known one) or two (interpolation:
            the frames either side of the gap; the offset blends linearly between them).
        frames: (M,) the frames to return.
    """
    offs = [real[f, 0] - retrieved[f, 0] for f in anchor_frames]
    if len(offs) == 1:
        off = np.repeat(offs[0][None], len(frames), 0)
    else:
        a, b = anchor_frames
        w = ((frames - a) / max(b - a, 1))[:, None]
        off = (1 - w) * offs[0] + w * offs[1]
    return retrieved[frames] + off[:, None, :]


def grasp_side(keypoints: np.ndarray, obj, part: str, q: np.ndarray) -> str:
    """Where across ``part`` a hand holds it: the left / right / centre of the part's surface
    point nearest the hand (its 21 keypoints' centroid) at the frame of closest approach in
    the sequence's first half.

    On real held-out sequences this agrees with the side their instruction names in 83% of
    those that name one (the instruction's own grasp point: 92%; ``benchmarks/bench_lm.py``
    prints the figure for the sequences it measures).

    Args:
        keypoints: (T, 21, 3) the sequence's keypoints, object frame, m.
        obj: the articulated object.
        part: the held part's name.
        q: (J,) the object's joint values at the start.

    Returns:
        ``"left"``, ``"right"`` or ``"centre"`` (the captions' convention).
    """
    from haoi_envs.data.captions import location_of
    from policies.lm.side_constraint import part_surface

    pts, bounds = part_surface(obj, part, q)
    kp = np.asarray(keypoints, dtype=np.float64)
    half = kp[: max(1, len(kp) // 2)].mean(1)  # (T/2, 3) hand centroids
    d = np.linalg.norm(half[:, None, :] - pts[None], axis=-1)  # (T/2, P)
    t, p = np.unravel_index(int(d.argmin()), d.shape)
    return location_of(pts[p], bounds)


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate k / n (:func:`haoi_envs.stats.wilson`;
    ``(nan, nan)`` when ``n`` is 0)."""
    from haoi_envs.stats import wilson

    return (float("nan"), float("nan")) if n == 0 else wilson(k, n, z)
