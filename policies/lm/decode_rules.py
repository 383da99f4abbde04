"""Generation under the instruction's decoding rules: where to hold and the stated amount.

:func:`generate_with_rules` is what :meth:`TokenPolicy.propose
<policies.lm.policy.TokenPolicy.propose>` runs for the generation task: it builds the rules
that apply (:class:`DecodeRules`: the grasp's <g> mask of :mod:`policies.lm.side_constraint` and
:mod:`policies.lm.region_constraint`, the <j> rule of :mod:`policies.lm.amount_constraint`),
draws the n outputs under them, and gives each output whose own first keyframe holds the part
off the named side or region, or holds no fingertip within reach of it
(:mod:`policies.lm.reach_constraint`), a second draw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from policies.lm.constraint import DecodeConstraint, RowConstraints, entry_mask, every_entry
from policies.lm.generate import SamplingConfig, generate
from policies.lm.model import Conditioning
from policies.lm.prompts import Prompt

GRASP_PASSES = 1
"""Draws again at most per output for the grasp rules (each masked with the last draw's own
first keyframe)."""


@dataclass(frozen=True)
class DecodeRules:
    """The rules of one instruction for one object.

    Attributes:
        side: the side the instruction names when the grasp is kept to it, else ``None``.
        grasp_mask: (V,) bool <g> ids of the first keyframe on that side and at that region,
            or ``None``.
        constraints: the other rules (the stated amount's :class:`JointAmount
            <policies.lm.amount_constraint.JointAmount>`), possibly none.
        reach: redraw outputs whose first keyframe has no fingertip within this many metres of
            the moved part (:mod:`policies.lm.reach_constraint`); ``None``: no such rule.
        region: the label of the grasp region the instruction names when the grasp is kept to
            it (:mod:`policies.lm.region_constraint`), else ``None``.
    """

    side: str | None = None
    grasp_mask: torch.Tensor | None = None
    constraints: list[DecodeConstraint] = field(default_factory=list)
    reach: float | None = None
    region: str | None = None


def rules_for(
    tokenizer,
    vocab,
    obj,
    joint: int,
    q0: np.ndarray,
    instruction: str,
    probe: torch.Tensor,
    max_frames: int,
    keep_side: bool = True,
    keep_amount: bool = True,
    keep_reach: bool = True,
) -> DecodeRules:
    """The rules that apply to an instruction (none of a kind that is off or not stated).

    Args:
        tokenizer: the frozen tokenizer.
        vocab: the language model's vocabulary.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.
        instruction: the instruction.
        probe: (columns,) tokens of a frame at the start state.
        max_frames: the output's length bound (frames).
        keep_side: keep the grasp where the words say: on the named side, at the named region
            (:mod:`policies.lm.region_constraint`).
        keep_amount: keep the joint's tokens to the stated amount.
        keep_reach: keep the grasp keyframe's fingertips within reach of the moved part.
    """
    from policies.lm.amount_constraint import amount_constraint
    from policies.lm.instruction import parse_instruction
    from policies.lm.region_constraint import named_region
    from policies.lm.side_constraint import side_mask

    constraints: list[DecodeConstraint] = []
    if keep_amount:
        rule = amount_constraint(tokenizer, vocab, obj, joint, q0, instruction, probe, max_frames)
        if rule is not None:
            constraints.append(rule)
    side, mask = None, None
    if "g" not in vocab.token_names:  # no grasp token (a one-codebook tokenizer): no grasp rules
        return DecodeRules(None, None, constraints)
    region = None
    if keep_side:
        side = parse_instruction(instruction).side
        region = named_region(instruction, obj, obj.joints[joint].part)
        if region is None:
            mask = side_mask(tokenizer, vocab, obj, joint, q0, side, probe)
        else:
            mask = where_mask(tokenizer, vocab, obj, joint, q0, side, region, probe)
    from policies.lm.reach_constraint import REACH_M

    return DecodeRules(side, mask, constraints, REACH_M if keep_reach else None, region)


def where_mask(
    tokenizer, vocab, obj, joint: int, q0: np.ndarray, side, region: str, probe: torch.Tensor
) -> torch.Tensor | None:
    """The <g> ids whose hand holds the part at ``region`` and, if one is named, on ``side``;
    where none is on both, those at the region, else those on the side (``None`` when none is
    at either)."""
    col = vocab.token_names.index("g")
    rows = every_entry(probe, col, vocab.codebook_size)
    rules = DecodeRules(side, region=region)
    on_side, _, at = _grasp_checks(tokenizer, obj, joint, q0, rows, rules)
    for ok in (on_side & at, at, *([on_side] if side is not None else [])):
        if ok.any():
            return entry_mask(vocab, col, ok)
    return None


@dataclass(frozen=True)
class RowRules:
    """One output row's rules and what they read (:func:`generate_rows_with_rules`).

    Attributes:
        rules: :func:`rules_for`'s rules of the row's instruction and object.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.
    """

    rules: DecodeRules
    obj: object
    joint: int
    q0: np.ndarray


def generate_with_rules(
    model,
    tokenizer,
    cond: Conditioning,
    prompt: Prompt,
    sampling: SamplingConfig,
    seed: int | None,
    rules: DecodeRules,
    obj,
    joint: int,
    q0: np.ndarray,
) -> list[torch.Tensor]:
    """Draws ``len(cond)`` outputs of one prompt under ``rules``.

    Args:
        model: the language model.
        tokenizer: the frozen tokenizer.
        cond: the n samples' prefix inputs.
        prompt: the generation prompt.
        sampling: temperature, top-k, top-p, cache.
        seed: seed of the draws.
        rules: :func:`rules_for`'s rules.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.

    Returns:
        n tensors (M, columns) int64 of codebook indices.
    """
    row = RowRules(rules, obj, joint, q0)
    n = len(cond)
    return generate_rows_with_rules(model, tokenizer, cond, [prompt] * n, sampling, seed, [row] * n)


def _batch_rules(rows: list[RowRules], vocab) -> tuple[torch.Tensor | None, list]:
    """(grasp mask (V,) or (B, V) or None, constraints) of a batch whose rows have ``rows``."""
    if all(r is rows[0] for r in rows):  # one instruction's n samples
        return rows[0].rules.grasp_mask, list(rows[0].rules.constraints)
    masks = [r.rules.grasp_mask for r in rows]
    mask = None
    if any(m is not None for m in masks):
        free = torch.ones(vocab.size, dtype=torch.bool)
        mask = torch.stack([free if m is None else m for m in masks])
    groups: dict[int, tuple[list[int], RowRules]] = {}
    for k, r in enumerate(rows):
        groups.setdefault(id(r), ([], r))[0].append(k)
    per_rule = [(torch.as_tensor(ks), c) for ks, r in groups.values() for c in r.rules.constraints]
    return mask, [RowConstraints(per_rule)] if per_rule else []


def _misses(tokenizer, outs: list[torch.Tensor], rows: list[RowRules]) -> list[int]:
    """:func:`first_frame_misses` of every output under its own row's rules."""
    misses = [0] * len(outs)
    groups: dict[int, list[int]] = {}
    for k, r in enumerate(rows):
        groups.setdefault(id(r), []).append(k)
    for ks in groups.values():
        r = rows[ks[0]]
        got = first_frame_misses(tokenizer, r.obj, r.joint, r.q0, [outs[k] for k in ks], r.rules)
        for k, m in zip(ks, got, strict=True):
            misses[k] = m
    return misses


def generate_rows_with_rules(
    model,
    tokenizer,
    cond: Conditioning,
    prompts: list[Prompt],
    sampling: SamplingConfig,
    seed: int | None,
    rows: list[RowRules],
) -> list[torch.Tensor]:
    """Draws one output per prompt, each under its own row's rules (the instructions of many
    objects in one batch, or one instruction's n samples).

    Args:
        model: the language model.
        tokenizer: the frozen tokenizer.
        cond: the B prompts' prefix inputs.
        prompts: B generation prompts of equal length and bounds.
        sampling: temperature, top-k, top-p, cache.
        seed: seed of the draws.
        rows: B rules (rows of one instruction may share one :class:`RowRules`).

    Returns:
        B tensors (M, columns) int64 of codebook indices.
    """
    mask, constraints = _batch_rules(rows, model.vocab)
    outs = generate(model, cond, prompts, sampling, seed, grasp_mask=mask, constraints=constraints)
    if all(r.rules.side is None and r.rules.reach is None and r.rules.region is None for r in rows):
        return outs
    # Further passes: outputs whose own first keyframe holds the part elsewhere, or with no
    # fingertip within reach, drawn again with <g> entries that fix it with that frame's tokens.
    misses = _misses(tokenizer, outs, rows)
    for _ in range(GRASP_PASSES):
        masks = {}
        for k, miss in enumerate(misses):
            if miss:
                r = rows[k]
                m = grasp_mask_of(tokenizer, model.vocab, r.obj, r.joint, r.q0, outs[k][0], r.rules)
                if m is not None:
                    masks[k] = m
        if not masks:
            break
        redo = sorted(masks)
        sub = [rows[k] for k in redo]
        _, sub_constraints = _batch_rules(sub, model.vocab)
        new = generate(
            model,
            cond.take(torch.as_tensor(redo)),
            [prompts[k] for k in redo],
            sampling,
            seed,
            grasp_mask=torch.stack([masks[k] for k in redo]),
            constraints=sub_constraints,
        )
        again = _misses(tokenizer, new, sub)
        changed = False
        for k, o, miss in zip(redo, new, again, strict=True):
            if miss < misses[k]:
                outs[k], misses[k], changed = o, miss, True
        if not changed:
            break
    return outs


def _grasp_checks(tokenizer, obj, joint: int, q0: np.ndarray, rows: torch.Tensor, rules):
    """(side held (R,), fingertip within reach (R,), region held (R,)) bool of the frames
    ``rows`` (R, columns); a rule that is off holds everywhere."""
    from policies.lm.reach_constraint import reach_ok
    from policies.lm.region_constraint import hand_regions
    from policies.lm.side_constraint import hand_location

    part = obj.joints[joint].part
    with torch.no_grad():
        kp = tokenizer.decode(rows, obj, joint=joint).keypoints.numpy()  # (R, 21, 3)
    ones = np.ones(len(rows), dtype=bool)
    side = (
        ones
        if rules.side is None
        else np.asarray([w == rules.side for w in hand_location(kp.mean(1), obj, part, q0)])
    )
    reach = ones if rules.reach is None else reach_ok(kp, obj, part, q0, rules.reach)
    region = (
        ones
        if rules.region is None
        else np.asarray([w == rules.region for w in hand_regions(kp, obj, joint, q0)])
    )
    return side, reach, region


def first_frame_misses(tokenizer, obj, joint: int, q0: np.ndarray, outputs, rules) -> list[int]:
    """How many of the grasp rules (named side, reach, named region) each output's first
    keyframe breaks (0 for an empty output)."""
    rows = [k for k, o in enumerate(outputs) if len(o)]
    out = [0] * len(outputs)
    if rows:
        first = torch.stack([outputs[k][0] for k in rows])
        side, reach, region = _grasp_checks(tokenizer, obj, joint, q0, first, rules)
        for k, s, r, g in zip(rows, side, reach, region, strict=True):
            out[k] = int(not s) + int(not r) + int(not g)
    return out


def grasp_mask_of(
    tokenizer, vocab, obj, joint: int, q0: np.ndarray, frame: torch.Tensor, rules
) -> torch.Tensor | None:
    """(V,) bool <g> ids that, with ``frame``'s other tokens, keep every grasp rule; where none
    does, those that keep the named side and region, the region, the side, or else the reach;
    ``None`` when no entry helps."""
    col = vocab.token_names.index("g")
    n = vocab.codebook_size
    rows = every_entry(frame, col, n)
    side, reach, region = _grasp_checks(tokenizer, obj, joint, q0, rows, rules)
    # Every rule, then where to hold (side and region, the region, the side), then the reach.
    order = [side & region & reach]
    if rules.side is not None or rules.region is not None:
        order.append(side & region)
        if rules.region is not None:
            order.append(region)
        if rules.side is not None:
            order.append(side)
    order.append(reach)
    ok = next((o for o in order if o.any()), order[-1])
    if not ok.any() or ok.all():  # nothing helps, or nothing to choose between
        return None
    return entry_mask(vocab, col, ok)
