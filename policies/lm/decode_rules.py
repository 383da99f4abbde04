"""Generation under the instruction's decoding rules: where to hold and the stated amount.

:func:`generate_with_rules` is what :meth:`TokenPolicy.propose
<policies.lm.policy.TokenPolicy.propose>` runs for the generation task: it builds the rules
that apply (:class:`DecodeRules`: the grasp's <g> mask of :mod:`policies.lm.side_constraint`,
:mod:`policies.lm.region_constraint` and :mod:`policies.lm.orientation_constraint`, the <j> rule
of :mod:`policies.lm.amount_constraint`), draws the n outputs under them, and gives each output
whose own first keyframe holds the part off the named side or region, faces another way than the
words say, or holds no fingertip within reach of it or nothing on its pushing side
(:mod:`policies.lm.reach_constraint`), a second draw.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TypeAlias

import numpy as np
import torch

from policies.lm.constraint import DecodeConstraint, RowConstraints, entry_mask, every_entry
from policies.lm.generate import SamplingConfig, generate
from policies.lm.model import Conditioning
from policies.lm.orientation_constraint import HandOrientation
from policies.lm.prompts import Prompt

GRASP_PASSES = 2
"""Draws again at most per output for the grasp rules (each masked with the last draw's own
first keyframe)."""
RULE_ORDER: tuple[str, ...] = ("reach", "side", "region", "orientation")
"""The grasp rules, the most important first: a redraw that breaks as many rules as the output
it would replace is kept when what it breaks comes later here (a hand on the named side facing
the wrong way beats one facing the named way on the other side; a hand within reach beats
either)."""


@dataclass(frozen=True)
class DecodeRules:
    """The rules of one instruction for one object.

    Attributes:
        side: the side the instruction names when the grasp is kept to it, else ``None``.
        grasp_mask: (V,) bool <g> ids of the first keyframe on that side, at that region and
            facing that way (or the first fallback tier some entry keeps, :func:`where_mask`),
            or ``None``.
        constraints: the other rules (the stated amount's :class:`JointAmount
            <policies.lm.amount_constraint.JointAmount>`), possibly none.
        reach: redraw outputs whose first keyframe has no fingertip within this many metres of
            the moved part (:mod:`policies.lm.reach_constraint`); ``None``: no such rule.
        region: the label of the grasp region the instruction names when the grasp is kept to
            it (:mod:`policies.lm.region_constraint`), else ``None``.
        orientation: the palm and finger directions the instruction names when the grasp is
            kept to them (:mod:`policies.lm.orientation_constraint`), else ``None``.
        push: with ``reach``, the grasp keyframe must also hold a keypoint within ``reach``
            on the part's pushing side (:func:`policies.lm.reach_constraint.push_ok`) for the
            way the joint moves: ``way`` when the words say it, else the output's own decoded
            motion.
        way: the way the instruction moves the joint (+1: its value grows, -1: it shrinks;
            :meth:`~policies.lm.instruction.InstructionFacts.motion_sign`), or ``None``.
    """

    side: str | None = None
    grasp_mask: torch.Tensor | None = None
    constraints: list[DecodeConstraint] = field(default_factory=list)
    reach: float | None = None
    region: str | None = None
    orientation: HandOrientation | None = None
    push: bool = False
    way: float | None = None

    @property
    def amount(self) -> tuple[float, ...]:
        """The values the instruction's stated amount means (rad or m; the :class:`JointAmount
        <policies.lm.amount_constraint.JointAmount>` rule's targets), empty without that rule."""
        from policies.lm.amount_constraint import JointAmount

        for c in self.constraints:
            if isinstance(c, JointAmount):
                return tuple(float(t) for t in c.targets.tolist())
        return ()

    @property
    def where(self) -> bool:
        """Whether a rule of where or how to hold (side, region, orientation) applies."""
        return self.side is not None or self.region is not None or self.orientation is not None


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
    keep_orientation: bool = True,
    keep_push: bool = True,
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
            (:mod:`policies.lm.region_constraint`). Words that name a region lying only off
            the named side (:func:`~policies.lm.region_constraint.region_locations`) keep the
            side and drop the region.
        keep_amount: keep the joint's tokens to the stated amount.
        keep_reach: keep the grasp keyframe's fingertips within reach of the moved part.
        keep_orientation: keep the grasp's palm and fingers facing the way the words say
            (:mod:`policies.lm.orientation_constraint`; only with ``keep_side``).
        keep_push: with ``keep_reach``, keep a keypoint of the grasp keyframe within reach on
            the part's pushing side for the way the joint goes (the words', else the output's
            own decoded motion, :func:`motion_ways`).
    """
    from policies.lm.amount_constraint import amount_constraint
    from policies.lm.instruction import parse_instruction
    from policies.lm.orientation_constraint import named_orientation
    from policies.lm.region_constraint import named_region, region_locations
    from policies.lm.side_constraint import part_locations

    constraints: list[DecodeConstraint] = []
    if keep_amount:
        rule = amount_constraint(tokenizer, vocab, obj, joint, q0, instruction, probe, max_frames)
        if rule is not None:
            constraints.append(rule)
    if "g" not in vocab.token_names:  # no grasp token (a one-codebook tokenizer): no grasp rules
        return DecodeRules(None, None, constraints)
    from policies.lm.reach_constraint import REACH_M

    facts = parse_instruction(instruction)
    reach = REACH_M if keep_reach else None
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    push = keep_reach and keep_push
    way = facts.motion_sign(float(q0[joint]), lo, hi)
    if not keep_side:
        return DecodeRules(None, None, constraints, reach, push=push, way=way)
    part = obj.joints[joint].part
    region = named_region(instruction, obj, part)
    if region is not None and facts.side is not None:
        on_side = region_locations(obj, part, region, q0)
        if facts.side not in on_side and facts.side in part_locations(obj, part, q0):
            region = None  # words that contradict themselves: the side is kept, not the region
    said = named_orientation(instruction)
    orientation = said if keep_orientation and said.named else None
    rules = DecodeRules(facts.side, None, constraints, reach, region, orientation, push, way)
    if not rules.where:
        return rules
    return replace(rules, grasp_mask=where_mask(tokenizer, vocab, obj, joint, q0, rules, probe))


def where_mask(
    tokenizer, vocab, obj, joint: int, q0: np.ndarray, rules: DecodeRules, probe: torch.Tensor
) -> torch.Tensor | None:
    """The <g> ids whose hand, completed by ``probe``'s other tokens, holds the part where
    and how ``rules`` say (side, region, orientation); where no entry keeps all of them, the
    first set of :func:`_where_tiers` some entry keeps (``None`` when none keeps any). The
    other arguments are :func:`rules_for`'s; of ``rules``, the ``side``, ``region`` and
    ``orientation`` are read."""
    col = vocab.token_names.index("g")
    rows = every_entry(probe, col, vocab.codebook_size)
    checks = _grasp_checks(tokenizer, obj, joint, q0, rows, replace(rules, reach=None))
    for ok in _where_tiers(checks, rules):
        if ok.any():
            return entry_mask(vocab, col, ok)
    return None


def _where_tiers(checks: dict[str, np.ndarray], rules: DecodeRules) -> list[np.ndarray]:
    """The sets of entries to fall back through, best first: every where-rule kept, then the
    side and the region, the region, the side (each first with the orientation), then the
    orientation alone; only the rules that apply are named."""
    active = [n for n in ("side", "region", "orientation") if getattr(rules, n) is not None]
    facing = ("orientation",) if "orientation" in active else ()
    sets: list[tuple[str, ...]] = []
    for names in (("side", "region"), ("region",), ("side",)):
        kept = tuple(n for n in names if n in active)
        if kept:
            sets += [kept + facing, kept]
    sets = list(dict.fromkeys([*sets, *([facing] if facing else [])]))
    return [np.logical_and.reduce([checks[n] for n in names]) for names in sets]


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


Miss: TypeAlias = tuple[int, tuple[bool, ...]]
"""How badly an output's first keyframe misses the grasp rules: the number it breaks, then
which (in :data:`RULE_ORDER`); the smaller is the better (tuple order). An empty output ranks
below every other (:data:`EMPTY_MISS`)."""
EMPTY_MISS: Miss = (len(RULE_ORDER) + 1, ())
"""The :data:`Miss` of an output with no keyframe: never kept over one that has some."""


def _misses(tokenizer, outs: list[torch.Tensor], rows: list[RowRules]) -> list[Miss]:
    """:func:`first_frame_broken` of every output under its own row's rules, as :data:`Miss`."""
    misses: list[Miss] = [(0, ())] * len(outs)
    groups: dict[int, list[int]] = {}
    for k, r in enumerate(rows):
        groups.setdefault(id(r), []).append(k)
    for ks in groups.values():
        r = rows[ks[0]]
        got = first_frame_broken(tokenizer, r.obj, r.joint, r.q0, [outs[k] for k in ks], r.rules)
        for k, b in zip(ks, got, strict=True):
            misses[k] = (int(b.sum()), tuple(bool(x) for x in b)) if len(outs[k]) else EMPTY_MISS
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
    if all(not r.rules.where and r.rules.reach is None for r in rows):
        return outs
    # Further passes: outputs whose own first keyframe holds the part elsewhere, or with no
    # fingertip within reach or nothing on its pushing side, drawn again with <g> entries that
    # fix it with that frame's tokens.
    misses = _misses(tokenizer, outs, rows)
    for _ in range(GRASP_PASSES):
        masks = {}
        for k, miss in enumerate(misses):
            if miss[0] and len(outs[k]):  # an empty output has no frame to build a mask on
                r = rows[k]
                way = motion_ways(tokenizer, r.obj, r.joint, r.q0, [outs[k]], r.rules)[0]
                m = grasp_mask_of(
                    tokenizer, model.vocab, r.obj, r.joint, r.q0, outs[k][0], r.rules, way
                )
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
        changed = False  # a redraw is kept when it breaks fewer rules, or as many less important
        for k, o, miss in zip(redo, new, again, strict=True):
            if miss < misses[k]:
                outs[k], misses[k], changed = o, miss, True
        if not changed:
            break
    return outs


def motion_ways(
    tokenizer, obj, joint: int, q0: np.ndarray, outputs, rules: DecodeRules
) -> np.ndarray:
    """(N,) the way each output moves the joint, for the pushing side: the instruction's
    (``rules.way``) when it says, else the sign of the output's own decoded joint change from
    the start to its last keyframe (0 for an output that does not move it, or with the rule
    off)."""
    ways = np.zeros(len(outputs))
    if not rules.push or rules.reach is None:
        return ways
    if rules.way is not None:
        return np.full(len(outputs), float(rules.way))
    axis = obj.joint_axis_world(joint, None)
    axis = axis / np.linalg.norm(axis)
    for k, out in enumerate(outputs):
        if len(out) < 2:
            continue
        with torch.no_grad():
            dec = tokenizer.decode(out[-1:], obj, joint=joint)
        if dec.joint_vec is not None:
            ways[k] = float(np.sign(float(dec.joint_vec.numpy()[0] @ axis) - float(q0[joint])))
    return ways


def _grasp_checks(
    tokenizer, obj, joint: int, q0: np.ndarray, rows: torch.Tensor, rules, ways=None
) -> dict[str, np.ndarray]:
    """Which of the frames ``rows`` (R, columns) keep each grasp rule: ``{"side", "reach",
    "region", "orientation"}`` -> (R,) bool; a rule that is off holds everywhere. With
    ``rules.push`` the reach also asks for a keypoint on the pushing side for each row's way
    of moving (``ways``, (R,) or a scalar: +1, -1, or 0 where it is not known)."""
    from policies.lm.orientation_constraint import orientation_held
    from policies.lm.reach_constraint import push_ok, reach_ok
    from policies.lm.region_constraint import hand_regions
    from policies.lm.side_constraint import hand_location

    part = obj.joints[joint].part
    with torch.no_grad():
        decoded = tokenizer.decode(rows, obj, joint=joint)
    kp = decoded.keypoints.numpy()  # (R, 21, 3)
    ones = np.ones(len(rows), dtype=bool)
    side = (
        ones
        if rules.side is None
        else np.asarray([w == rules.side for w in hand_location(kp.mean(1), obj, part, q0)])
    )
    reach = ones if rules.reach is None else reach_ok(kp, obj, part, q0, rules.reach)
    if rules.reach is not None and rules.push and ways is not None:
        w = np.broadcast_to(np.asarray(ways, dtype=np.float64), (len(rows),))
        known = w != 0
        if known.any():
            pushed = push_ok(kp[known], obj, joint, q0, w[known], rules.reach)
            reach = reach.copy()
            reach[known] &= pushed
    region = (
        ones
        if rules.region is None
        else np.asarray([w == rules.region for w in hand_regions(kp, obj, joint, q0)])
    )
    orientation = (
        ones
        if rules.orientation is None
        else orientation_held(decoded.rot.numpy(), rules.orientation)
    )
    return {"side": side, "reach": reach, "region": region, "orientation": orientation}


def first_frame_broken(tokenizer, obj, joint: int, q0: np.ndarray, outputs, rules) -> np.ndarray:
    """(N, 4) bool: which grasp rules of :data:`RULE_ORDER` (reach and pushing side, named side,
    named region, named orientation) each output's first keyframe breaks (none for an empty
    output)."""
    rows = [k for k, o in enumerate(outputs) if len(o)]
    out = np.zeros((len(outputs), len(RULE_ORDER)), dtype=bool)
    if rows:
        first = torch.stack([outputs[k][0] for k in rows])
        ways = motion_ways(tokenizer, obj, joint, q0, [outputs[k] for k in rows], rules)
        checks = _grasp_checks(tokenizer, obj, joint, q0, first, rules, ways)
        out[rows] = ~np.stack([checks[n] for n in RULE_ORDER], axis=1)
    return out


def first_frame_misses(tokenizer, obj, joint: int, q0: np.ndarray, outputs, rules) -> list[int]:
    """How many of the grasp rules each output's first keyframe breaks (0 for an empty output;
    :func:`first_frame_broken`)."""
    return [int(b) for b in first_frame_broken(tokenizer, obj, joint, q0, outputs, rules).sum(1)]


def grasp_mask_of(
    tokenizer,
    vocab,
    obj,
    joint: int,
    q0: np.ndarray,
    frame: torch.Tensor,
    rules,
    way: float = 0.0,
) -> torch.Tensor | None:
    """(V,) bool <g> ids that, with ``frame``'s other tokens, keep every grasp rule (the
    pushing side for the way ``way`` the output moves the joint, :func:`motion_ways`); where
    none does, those that keep the where-rules' first tier some entry keeps
    (:func:`_where_tiers`), or else the reach; ``None`` when no entry helps."""
    col = vocab.token_names.index("g")
    n = vocab.codebook_size
    rows = every_entry(frame, col, n)
    checks = _grasp_checks(tokenizer, obj, joint, q0, rows, rules, way)
    order = [np.logical_and.reduce(list(checks.values()))]
    if rules.where:
        order += _where_tiers(checks, rules)
    order.append(checks["reach"])
    ok = next((o for o in order if o.any()), order[-1])
    if not ok.any() or ok.all():  # nothing helps, or nothing to choose between
        return None
    return entry_mask(vocab, col, ok)
