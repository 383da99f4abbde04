"""Grammar-constrained, batched sampling with a key-value cache.

Each step allows only the ids the grammar lets stand there (:meth:`Vocabulary.allowed`): the
next column's range, or ``<HO>`` where a frame could start once the output holds
``min_frames`` frames, and ``<HO>`` alone at ``max_frames``. The same seed gives the same
sequences (on one device, for one batch composition).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from policies.lm.constraint import DecodeConstraint, FirstIdMask, apply_constraints
from policies.lm.errors import LMInputError
from policies.lm.model import Conditioning, ManipulationLM, check_sampling, sample_next
from policies.lm.prompts import NO_FRAME, Prompt
from policies.lm.vocab import HO_ID, PAD_ID


@dataclass(frozen=True)
class SamplingConfig:
    """How ids are drawn.

    Attributes:
        temperature: softmax temperature (0: greedy argmax; greedy decoding makes
            MultiModality zero, so evaluation samples).
        top_k: keep the k likeliest ids (0: all allowed ids).
        top_p: nucleus mass kept (1: all).
        use_cache: reuse the keys and values of earlier positions (the same ids either way).
    """

    temperature: float = 1.0
    top_k: int = 0
    top_p: float = 0.95
    use_cache: bool = True

    def __post_init__(self) -> None:
        check_sampling(self.temperature, self.top_k, self.top_p)


DEFAULT_SAMPLING = SamplingConfig()
"""Temperature 1, top-p 0.95, the cache on."""


@torch.no_grad()
def generate(
    model: ManipulationLM,
    cond: Conditioning,
    prompts: Sequence[Prompt],
    sampling: SamplingConfig | None = None,
    seed: int | None = None,
    grasp_mask: torch.Tensor | None = None,
    constraints: Sequence[DecodeConstraint] = (),
) -> list[torch.Tensor]:
    """Samples one output per prompt.

    Args:
        model: the language model.
        cond: the B prompts' prefix inputs.
        prompts: B prompts of one task with discrete parts of equal length and the same output
            bounds (e.g. n samples of one prompt, or the generation prompts of many objects).
        sampling: the sampling settings (default :data:`DEFAULT_SAMPLING`).
        seed: seed of the draws (``None``: the global generator).
        grasp_mask: (V,) or (B, V) bool: the ids allowed at the output's first id, the grasp's
            <g>, on top of the grammar (:func:`policies.lm.side_constraint.side_mask`); a row
            that allows none of the grammar's ids is left free (a :class:`FirstIdMask`).
        constraints: further rules on top of the grammar (:mod:`policies.lm.constraint`),
            applied in order after ``grasp_mask``.

    Returns:
        B tensors (M_b, columns) int64 of codebook indices, one row per output keyframe.

    Raises:
        LMInputError: prompts of different lengths, tasks or bounds, or a count that is not B.
    """
    sampling = sampling or DEFAULT_SAMPLING
    B = len(prompts)
    if B == 0 or len(cond) != B:
        raise LMInputError("prompts", f"{B} prompts for {len(cond)} conditionings")
    c = model.config
    P = len(prompts[0].ids)
    bounds = prompts[0].length_bounds(c)
    for p in prompts:
        if len(p.ids) != P or p.task != prompts[0].task or p.length_bounds(c) != bounds:
            raise LMInputError(
                "prompts",
                "a batch needs prompts of one task, equal length and "
                "equal output bounds; group them",
            )
    lo, hi = bounds
    rules = ([FirstIdMask(grasp_mask)] if grasp_mask is not None else []) + list(constraints)
    vocab = model.vocab
    n = vocab.columns
    dev = model.device
    gen = None
    if seed is not None:
        gen = torch.Generator(device=dev).manual_seed(int(seed))
    was = model.training
    model.eval()
    try:
        cond = cond.to(dev)
        ids = torch.stack([torch.cat([p.ids, torch.tensor([HO_ID])]) for p in prompts]).to(dev)
        frames = torch.stack([torch.cat([p.frames, torch.tensor([NO_FRAME])]) for p in prompts]).to(
            dev
        )
        logits, cache = model.step_logits(cond, ids, frames, None)
        out = torch.full((B, hi * n), PAD_ID, dtype=torch.long, device=dev)
        done = torch.zeros(B, dtype=torch.bool, device=dev)
        length = torch.zeros(B, dtype=torch.long, device=dev)
        for pos in range(hi * n + 1):
            allowed = model.grammar[vocab.allowed(pos, lo, hi)].expand(B, -1)
            if rules:
                allowed = apply_constraints(rules, pos, out[:, :pos], allowed, logits)
            nxt = sample_next(
                logits, allowed, sampling.temperature, sampling.top_k, sampling.top_p, gen
            )
            ended = nxt == HO_ID
            live = ~done & ~ended
            if pos < hi * n:
                out[live, pos] = nxt[live]
            length = torch.where(live, length + 1, length)
            done = done | ended
            if bool(done.all()) or pos == hi * n:
                break
            nxt = torch.where(done, torch.full_like(nxt, PAD_ID), nxt)
            fr = torch.full_like(nxt, prompts[0].frame_of_output(pos // n))
            fr = torch.where(done, torch.full_like(fr, NO_FRAME), fr)
            if sampling.use_cache:
                logits, cache = model.step_logits(cond, nxt[:, None], fr[:, None], cache)
            else:
                ids = torch.cat([ids, nxt[:, None]], 1)
                frames = torch.cat([frames, fr[:, None]], 1)
                logits, _ = model.step_logits(cond, ids, frames, None)
    finally:
        model.train(was)
    result = []
    for b in range(B):
        m = int(length[b]) // n
        result.append(vocab.ids_to_frames(out[b, : m * n].cpu()))
    return result
