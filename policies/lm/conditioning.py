"""The prompt's continuous inputs from an object, its moved joint and an instruction."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.constants import CATEGORIES
from policies.lm.config import LMConfig
from policies.lm.errors import LMInputError
from policies.lm.instruction import facts_vector, parse_instruction
from policies.lm.model import JOINT_DIM, Conditioning
from policies.lm.text_encoder import SentenceEncoder

POINT_SEED = 0
"""Seed of the conditioning clouds (fixed: the cloud is part of the model's input)."""
PRISMATIC_UNIT_M = 0.1
"""Prismatic joint values enter the joint token in units of 10 cm (revolute ones in rad)."""


@dataclass(frozen=True)
class ObjectInputs:
    """An object's part of the prompt.

    Attributes:
        points: (N, 5) cloud at the start state: xyz (m), moved-part flag, graspable flag.
        joint: (17,) joint features (:data:`~policies.lm.model.JOINT_DIM`).
        start: the moved joint's start value, rad or m.
        lo: its closed limit.
        hi: its open limit.
        revolute: whether it is revolute.
    """

    points: np.ndarray
    joint: np.ndarray
    start: float
    lo: float
    hi: float
    revolute: bool


def object_inputs(obj, joint: int, q_start: np.ndarray, num_points: int) -> ObjectInputs:
    """The object's prompt inputs at joint state ``q_start`` with ``joint`` to be moved.

    Raises:
        LMInputError: ``joint`` is not a joint of ``obj``, or ``q_start`` has the wrong length.
    """
    if not 0 <= int(joint) < obj.num_joints:
        raise LMInputError(
            "joint",
            f"{joint} is not a joint of {obj.name!r} (valid: {list(range(obj.num_joints))})",
        )
    q = np.asarray(q_start, dtype=np.float64).reshape(-1)
    if q.shape != (obj.num_joints,):
        raise LMInputError("q_start", f"expected ({obj.num_joints},) joint values, got {q.shape}")
    pc = obj.sample_point_cloud(n=num_points, q=q, seed=POINT_SEED)
    spec = obj.joints[int(joint)]
    moved = pc.part_id == obj.part_index(spec.part)
    points = np.concatenate([pc.points, moved[:, None], pc.graspable[:, None]], 1)
    revolute = spec.type == "revolute"
    unit = 1.0 if revolute else PRISMATIC_UNIT_M
    lo, hi = (float(v) for v in obj.joint_ranges[int(joint)])
    cat = np.zeros(len(CATEGORIES), dtype=np.float32)
    if obj.category in CATEGORIES:
        cat[CATEGORIES.index(obj.category)] = 1.0
    feats = np.concatenate(
        [
            obj.joint_axis_world(int(joint), q),
            obj.joint_origin_world(int(joint), q),
            [float(revolute), q[int(joint)] / unit, lo / unit, hi / unit],
            cat,
        ]
    ).astype(np.float32)
    assert feats.shape == (JOINT_DIM,)
    return ObjectInputs(points.astype(np.float32), feats, float(q[int(joint)]), lo, hi, revolute)


def conditioning(
    objects: Sequence[ObjectInputs],
    instructions: Sequence[str],
    encoder: SentenceEncoder,
    config: LMConfig,
) -> Conditioning:
    """The :class:`~policies.lm.model.Conditioning` of B prompts.

    Raises:
        LMInputError: an empty instruction, or mismatched lengths.
    """
    if len(objects) != len(instructions):
        raise LMInputError("instructions", f"{len(instructions)} for {len(objects)} objects")
    for s in instructions:
        if not isinstance(s, str) or not s.strip():
            raise LMInputError("instruction", f"must be a non-empty sentence, got {s!r}")
    facts = np.stack(
        [
            facts_vector(parse_instruction(s), o.start, o.lo, o.hi, o.revolute)
            for s, o in zip(instructions, objects, strict=True)
        ]
    )
    text, mask = encoder.encode(list(instructions))
    return Conditioning(
        torch.from_numpy(np.stack([o.points for o in objects])),
        torch.from_numpy(np.stack([o.joint for o in objects])),
        torch.from_numpy(facts),
        text[:, : config.max_text_tokens],
        mask[:, : config.max_text_tokens],
    )
