"""Generation under the instruction's decoding rules: the named side and the stated amount.

:func:`generate_with_rules` is what :meth:`TokenPolicy.propose
<policies.lm.policy.TokenPolicy.propose>` runs for the generation task: it builds the rules
that apply (:class:`DecodeRules`: the grasp's <g> mask of :mod:`policies.lm.side_constraint`,
the <j> rule of :mod:`policies.lm.amount_constraint`), draws the n outputs under them, and gives
each output whose own first keyframe holds the part off the named side a second draw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from policies.lm.constraint import DecodeConstraint
from policies.lm.generate import SamplingConfig, generate
from policies.lm.model import Conditioning
from policies.lm.prompts import Prompt


@dataclass(frozen=True)
class DecodeRules:
    """The rules of one instruction for one object.

    Attributes:
        side: the side the instruction names when the grasp is kept to it, else ``None``.
        grasp_mask: (V,) bool <g> ids of the first keyframe on that side, or ``None``.
        constraints: the other rules (the stated amount's :class:`JointAmount
            <policies.lm.amount_constraint.JointAmount>`), possibly none.
    """

    side: str | None = None
    grasp_mask: torch.Tensor | None = None
    constraints: list[DecodeConstraint] = field(default_factory=list)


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
        keep_side: keep the grasp on the named side.
        keep_amount: keep the joint's tokens to the stated amount.
    """
    from policies.lm.amount_constraint import amount_constraint
    from policies.lm.instruction import parse_instruction
    from policies.lm.side_constraint import side_mask

    constraints: list[DecodeConstraint] = []
    if keep_amount:
        rule = amount_constraint(tokenizer, vocab, obj, joint, q0, instruction, probe, max_frames)
        if rule is not None:
            constraints.append(rule)
    side, mask = None, None
    if keep_side:
        side = parse_instruction(instruction).side
        mask = side_mask(tokenizer, vocab, obj, joint, q0, side, probe)
    return DecodeRules(side, mask, constraints)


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
    from policies.lm.side_constraint import first_frame_sides, off_side_masks

    n = len(cond)
    outs = generate(
        model,
        cond,
        [prompt] * n,
        sampling,
        seed,
        grasp_mask=rules.grasp_mask,
        constraints=rules.constraints,
    )
    if rules.side is None:
        return outs
    # The second pass: outputs whose own first frame holds the part elsewhere.
    again = off_side_masks(tokenizer, model.vocab, obj, joint, q0, rules.side, outs)
    if again:
        redo = sorted(again)
        new = generate(
            model,
            cond.take(torch.as_tensor(redo)),
            [prompt] * len(redo),
            sampling,
            seed,
            grasp_mask=torch.stack([again[k] for k in redo]),
            constraints=rules.constraints,
        )
        sides = first_frame_sides(tokenizer, obj, joint, q0, new)
        for k, o, w in zip(redo, new, sides, strict=True):
            if w == rules.side:
                outs[k] = o
    return outs
