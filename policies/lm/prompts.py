"""Prompts of the three tasks, exactly as the paper sets them, and teacher-forced examples.

Every prompt starts with the continuous prefix (object, joint, the instruction's facts, the
instruction's tokens; :mod:`policies.lm.model`), then discrete ids:

* generation: ``<SG> j_0 <EG>`` (only the first frame's joint token) -> ``<HO> g1 l1 r1 j1 ...
  gK lK rK jK <HO>``;
* prediction: ``<SG>`` the first ``round(0.2 K)`` frames' tokens ``<EG>`` -> the rest;
* interpolation: ``<SG>`` the prefix's tokens ``<GAP>`` the suffix's tokens ``<EG>`` -> the
  gap's frames (40-50% of K, between the two).

Each id carries its keyframe index (the model embeds it), so an interpolation's output knows
which frames it fills. Evaluation uses fixed splits (:func:`eval_prompt`): prediction knows the
first ``round(prediction_fraction * K)`` frames; interpolation's gap is the middle
``round(mean(gap_fraction) * K)`` frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.errors import check_choice
from policies.lm.config import TASKS, LMConfig
from policies.lm.errors import LMInputError
from policies.lm.vocab import EG_ID, GAP_ID, HO_ID, IGNORE, SG_ID, Vocabulary

NO_FRAME = -1
"""Keyframe index of special ids."""


@dataclass(frozen=True)
class Prompt:
    """The discrete part of a prompt and what its output must be.

    Attributes:
        task: one of :data:`~policies.lm.config.TASKS`.
        ids: (P,) int64 ids ``<SG> ... <EG>``.
        frames: (P,) int64 keyframe index of each id (:data:`NO_FRAME` for special ids).
        output_frames: (M,) int64 keyframe indices the output must hold, in order, or ``None``
            for generation (free length from frame 0).
    """

    task: str
    ids: torch.Tensor
    frames: torch.Tensor
    output_frames: torch.Tensor | None

    def length_bounds(self, config: LMConfig) -> tuple[int, int]:
        """(min, max) frames of the output."""
        if self.output_frames is None:
            return config.min_frames, config.max_frames
        n = len(self.output_frames)
        return n, n

    def frame_of_output(self, k: int) -> int:
        """Keyframe index of the output's ``k``-th frame."""
        if self.output_frames is None:
            return k
        return int(self.output_frames[min(k, len(self.output_frames) - 1)])


def _frame_ids(vocab: Vocabulary, tokens: torch.Tensor, frames: np.ndarray) -> tuple[list, list]:
    ids = vocab.frames_to_ids(tokens[torch.as_tensor(frames, dtype=torch.long)]).tolist()
    fr = np.repeat(np.asarray(frames, dtype=np.int64), vocab.columns).tolist()
    return ids, fr


def build_prompt(
    task: str,
    tokens: torch.Tensor,
    vocab: Vocabulary,
    known: int = 0,
    gap: tuple[int, int] = (0, 0),
    num_frames: int | None = None,
) -> Prompt:
    """The prompt of one task from a sequence's keyframe tokens.

    Args:
        task: ``"generation"``, ``"prediction"`` or ``"interpolation"``.
        tokens: (K, columns) the known keyframes' tokens; for generation only frame 0's joint
            token is read, for prediction the first ``known`` frames, for interpolation the
            frames outside ``gap``.
        vocab: the vocabulary.
        known: prediction: frames given.
        gap: interpolation: [start, end) keyframes to fill (both sides must hold a frame).
        num_frames: K of the whole sequence (default ``len(tokens)``); prediction fills frames
            ``known .. num_frames - 1``.

    Raises:
        LMInputError: an unknown task, or a split that leaves nothing known or to fill.
    """
    check_choice("task", task, TASKS)
    K = int(num_frames if num_frames is not None else tokens.shape[0])
    ids, frames = [SG_ID], [NO_FRAME]
    out = None
    if task == "generation":
        if "j" in vocab.token_names:
            c = vocab.token_names.index("j")
            ids.append(int(vocab.frames_to_ids(tokens[:1])[c]))
            frames.append(0)
    elif task == "prediction":
        if not 1 <= known < K or known > tokens.shape[0]:
            raise LMInputError(
                "context",
                f"prediction needs 1 <= known frames < {K} and at most "
                f"the {tokens.shape[0]} given, got {known}",
            )
        i, f = _frame_ids(vocab, tokens, np.arange(known))
        ids += i
        frames += f
        out = torch.arange(known, K)
    else:
        a, b = gap
        if not 1 <= a < b < K or tokens.shape[0] < K:
            raise LMInputError(
                "context",
                f"interpolation needs a gap [a, b) with 1 <= a < b < "
                f"{K} and frames on both sides, got {gap}",
            )
        i, f = _frame_ids(vocab, tokens, np.arange(a))
        ids += [*i, GAP_ID]
        frames += [*f, NO_FRAME]
        i, f = _frame_ids(vocab, tokens, np.arange(b, K))
        ids += i
        frames += f
        out = torch.arange(a, b)
    ids.append(EG_ID)
    frames.append(NO_FRAME)
    return Prompt(task, torch.tensor(ids), torch.tensor(frames), out)


def eval_split(task: str, K: int, config: LMConfig) -> tuple[int, tuple[int, int]]:
    """The fixed (known, gap) of evaluation for a sequence of K keyframes."""
    known = min(K - 1, max(1, round(config.prediction_fraction * K)))
    g = min(K - 2, max(1, round(0.5 * sum(config.gap_fraction) * K)))
    a = max(1, (K - g) // 2)
    return known, (a, a + g)


def known_frames(task: str, K: int, config: LMConfig) -> np.ndarray:
    """(M,) int64 indices of the keyframes a completion task knows under :func:`eval_split`:
    the first ``known`` (prediction), all but the gap (interpolation)."""
    known, (a, b) = eval_split(task, K, config)
    return np.arange(known) if task == "prediction" else np.r_[0:a, b:K].astype(np.int64)


def eval_prompt(task: str, tokens: torch.Tensor, vocab: Vocabulary, config: LMConfig) -> Prompt:
    """The prompt of ``task`` for a whole sequence's tokens (K, columns) under the fixed split."""
    known, gap = eval_split(task, tokens.shape[0], config)
    return build_prompt(task, tokens, vocab, known=known, gap=gap)


def random_prompt(
    tokens: torch.Tensor, vocab: Vocabulary, config: LMConfig, rng: np.random.Generator
) -> Prompt:
    """A training prompt: the task drawn by ``config.task_weights``, its split at random."""
    w = np.asarray(config.task_weights, dtype=np.float64)
    task = TASKS[int(rng.choice(len(TASKS), p=w / w.sum()))]
    K = tokens.shape[0]
    known = min(K - 1, max(1, round(config.prediction_fraction * K)))
    lo, hi = config.gap_fraction
    g = min(K - 2, max(1, round(rng.uniform(lo, hi) * K)))
    a = int(rng.integers(1, max(2, K - g)))
    return build_prompt(task, tokens, vocab, known=known, gap=(a, min(a + g, K - 1)))


@dataclass(frozen=True)
class Example:
    """A teacher-forced example: the discrete input stream and its next-id targets.

    Attributes:
        ids: (L,) int64 input ids (prompt, ``<HO>``, the output but its last id).
        frames: (L,) int64 keyframe index of each input id.
        targets: (L,) int64 the next id, :data:`~policies.lm.vocab.IGNORE` inside the prompt.
        rows: (L,) int64 grammar row (:meth:`Vocabulary.column_mask`) of each target.
        output_start: index in ``ids`` of the opening ``<HO>``.
        weights: (L,) float32 weight of each target's NLL (1; ``config.grasp_weight`` on the
            first output keyframe of a generation prompt; 0 inside the prompt).
    """

    ids: torch.Tensor
    frames: torch.Tensor
    targets: torch.Tensor
    rows: torch.Tensor
    output_start: int
    weights: torch.Tensor


def teacher_forced(
    prompt: Prompt,
    tokens: torch.Tensor,
    vocab: Vocabulary,
    config: LMConfig,
    rng: np.random.Generator | None = None,
) -> Example:
    """The training example of ``prompt`` whose output is the sequence's own frames.

    Args:
        prompt: the prompt.
        tokens: (K, columns) the whole sequence's keyframe tokens.
        vocab: the vocabulary.
        config: ``corrupt_prob`` replaces input output-ids by random ids of their column.
        rng: the corruption's generator (``None``: no corruption).
    """
    K = tokens.shape[0]
    out_frames = np.arange(K) if prompt.output_frames is None else prompt.output_frames.numpy()
    out_ids, out_fr = _frame_ids(vocab, tokens, out_frames)
    lo, hi = prompt.length_bounds(config)
    hi = max(hi, len(out_frames))
    stream = [*prompt.ids.tolist(), HO_ID, *out_ids, HO_ID]
    frames = [*prompt.frames.tolist(), NO_FRAME, *out_fr, NO_FRAME]
    P = len(prompt.ids)
    ids = torch.tensor(stream[:-1])
    if rng is not None and config.corrupt_prob > 0 and out_ids:
        n = len(out_ids)
        hit = np.flatnonzero(rng.random(n) < config.corrupt_prob)
        if len(hit):
            cols = hit % vocab.columns
            new = rng.integers(0, vocab.codebook_size, len(hit))
            ids[P + 1 + hit] = torch.as_tensor(
                [vocab.offset(int(c)) + int(v) for c, v in zip(cols, new, strict=True)]
            )
    targets = torch.tensor(stream[1:])
    targets[:P] = IGNORE
    rows = torch.zeros(len(targets), dtype=torch.long)
    for p in range(len(targets) - P):
        rows[P + p] = vocab.allowed(p, lo, hi)
    weights = (targets != IGNORE).float()
    if prompt.task == "generation":  # the grasp: the first keyframe, after the opening <HO>
        weights[P : P + vocab.columns] *= config.grasp_weight
    return Example(ids, torch.tensor(frames[:-1]), targets, rows, P, weights)
