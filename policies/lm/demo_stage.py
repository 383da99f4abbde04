"""``haoi demo``'s ``propose`` stage: an instruction to a physically checked MANO-like sequence.

The shipped tokenizer and language model (:mod:`policies.defaults`) propose sequences for the
object; they are sampled (temperature 1, top-p 0.95), ranked by how well they agree with the
instruction's stated amount (:mod:`policies.lm.rerank`, best of two per kept proposal), and
replayed with physics in that order; the first whose object reaches the instructed target
through contact is kept (the closest one when none does). See :mod:`haoi_envs.demo_stages`.
"""

from __future__ import annotations

import re

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.demo_stages import GENERATED_FILE, DemoRequest, StageResult
from haoi_envs.errors import check_choice
from policies.lm.errors import LMInputError

TITLE = "MANO-like, generated"
DEMO_SAMPLING = (1.0, 0, 0.95)
"""Temperature, top-k, top-p of the proposals."""
RERANK = 2
"""Samples drawn per proposal; the more instruction-consistent is proposed."""


def resolve(request: DemoRequest):
    """(object, joint, start (J,), goal (J,), task, facts) of a request.

    Raises:
        LMInputError: no category in the words and none given, or no amount or direction that
            says where the joint should go.
    """
    from haoi_envs.data.synthesis import room_fraction
    from haoi_envs.objects import make_object
    from policies.defaults import read_manifest
    from policies.lm.instruction import parse_instruction

    text = request.instruction
    if not isinstance(text, str) or not text.strip():
        raise LMInputError(
            "instruction",
            "is empty; say what the hand should do, e.g. "
            '"Open the laptop\'s screen to 90 degrees."',
        )
    facts = parse_instruction(text)
    category = request.category or facts.category
    if category is None:
        raise LMInputError(
            "instruction",
            f"names no object in {text!r}; name one ({', '.join(CATEGORIES)}) or pass --category",
        )
    check_choice("category", category, CATEGORIES)
    instance = request.instance
    if instance is None:
        instance = int(read_manifest(request.models)["test_instances"][category][0])
    variant = request.variant
    if variant is None:  # "the dishwasher door", "the cabinet drawer": the part the words name
        from haoi_envs.objects.registry import variants

        words = set(re.findall(r"[a-z]+", text.lower()))
        named = [v for v in variants(category) if v in words]
        variant = named[0] if len(named) == 1 else None
    obj = make_object(category, instance, variant=variant)
    joint = 0
    if obj.num_joints > 1:
        names = [j.name for j in obj.joints]
        side = facts.side if facts.side in ("left", "right") else None
        if side is None:  # "the right temple": a side word that names the part
            words = set(re.findall(r"[a-z]+", text.lower()))
            side = "right" if "right" in words and "left" not in words else "left"
        joint = next((k for k, n in enumerate(names) if side in n), 0)
    kind = obj.joints[joint].type
    if facts.joint_type is not None and facts.joint_type != kind:
        said = "an angle" if facts.joint_type == "revolute" else "a length"
        want = "degrees" if kind == "revolute" else "cm"
        raise LMInputError(
            "instruction",
            f"gives {said} in {text!r}, but the {category}'s {obj.joints[joint].name} "
            f"({obj.variant}) is {kind}: give the amount in {want}, or name another part",
        )
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    closing = facts.direction == "close"
    start = np.asarray(obj.joint_ranges)[:, 0].astype(np.float64)
    if closing:
        start[joint] = hi
    else:  # a shut lid leaves a hook no room under its edge: ajar, as the dataset's hooks start
        room = room_fraction(obj, obj.joints[joint].part, "open", strategies=("hook",))
        start[joint] = lo + room * (hi - lo)
    delta = facts.delta(float(start[joint]), lo, hi)
    if delta is None and facts.amount is None and facts.direction is not None:
        delta = (lo if closing else hi) - float(start[joint])  # "Close the door.": all the way
    if delta is None or abs(delta) < 1e-6:
        raise LMInputError(
            "instruction",
            f"says neither how far nor to where in {text!r}; say e.g. 'to 90 degrees', "
            "'by 30 degrees', 'all the way' (and open or close)",
        )
    goal = start.copy()
    goal[joint] = float(np.clip(start[joint] + delta, lo, hi))
    task = "close" if goal[joint] < start[joint] else "open"
    return obj, joint, start, goal, task, facts


def first_passing(seqs, obj, target: float, env) -> tuple[int, list]:
    """Replays proposals with physics in order until one reaches ``target``.

    Args:
        seqs: the proposals (:class:`~policies.lm.policy.GeneratedSequence`), best first.
        obj: their object.
        target: the moved joint's instructed value, rad or m.
        env: an unwrapped MANO-like environment of the object (reset by each check).

    Returns:
        The index of the first that passes (the one that ended closest to the target when
        none does), and the checks made (:class:`~policies.lm.physics_check.PhysicsCheck`).
    """
    from policies.lm.physics_check import physics_check

    checks = []
    for k, s in enumerate(seqs):
        c = physics_check(
            s.as_dict(), obj.category, obj.instance, obj.variant or None, target, env=env
        )
        checks.append(c)
        if c.success:
            return k, checks
    return int(np.argmin([c.error for c in checks])), checks


def propose(request: DemoRequest) -> StageResult:
    """Runs the stage; writes ``generated.npz``."""
    import gymnasium as gym

    from haoi_envs.envs.registration import env_id
    from policies.defaults import default_token_policy
    from policies.lm.generate import SamplingConfig
    from policies.lm.policy import GeneratedSequence

    obj, joint, start, goal, task, _ = resolve(request)
    policy = default_token_policy(root=request.models)
    seqs = policy.propose(
        request.instruction,
        obj,
        n=request.proposals,
        seed=request.seed,
        joint=joint,
        q_start=start,
        sampling=SamplingConfig(*DEMO_SAMPLING),
        rerank=RERANK,
    )
    env = gym.make(
        env_id(obj.category, "MANO"), instance=obj.instance, variant=obj.variant or None
    ).unwrapped
    env.reset(seed=0)
    try:
        best, checks = first_passing(seqs, obj, float(goal[joint]), env)
    finally:
        env.close()
    seq, check = seqs[best], checks[best]
    meta = {**seq.meta, "task": task, "start": start, "goal": goal}
    GeneratedSequence(seq.tokens, seq.arrays, meta).save(request.path(GENERATED_FILE))
    from policies.lm.render import generated_frames

    frames = generated_frames(seq, width=request.size, height=request.size, caption=None)
    revolute = obj.joints[joint].type == "revolute"
    unit = 180.0 / np.pi if revolute else 100.0
    metrics = {
        "category": obj.category,
        "instance": int(obj.instance or 0),
        "joint": obj.joints[joint].name,
        "unit": "deg" if revolute else "cm",
        "start": float(start[joint] * unit),
        "target": float(goal[joint] * unit),
        "reached": float(check.reached * unit),
        "success": bool(check.success),
        "penetration_mm": round(check.penetration_mm, 2),
        "proposals_checked": len(checks),
        "proposals_passed": sum(c.success for c in checks),
        "kept": best,
    }
    note = "" if check.success else "no proposal reached the target; closest shown"
    return StageResult(TITLE, frames, float(seq.meta["timestep"]), metrics, note)
