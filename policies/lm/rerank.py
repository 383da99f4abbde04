"""Instruction-consistency reranking: sample more, keep the proposals that do what the words say.

The instruction's numbers (:func:`policies.lm.instruction.parse_instruction`) give the joint
value it asks for and, when it names one, the side to hold. A proposal is scored by how far its
decoded joint ends from that value, in units of the success tolerance (5 degrees, 1 cm), plus a
penalty when the hand holds another side than the named one (:func:`grasp_side`), plus how far
the hand lets go of the moving part (:func:`hold_gap`: a hand that follows the part keeps a
fingertip on it at every frame's joint state);
:meth:`~policies.lm.policy.TokenPolicy.propose` with ``rerank=R`` samples ``R * n`` proposals and
keeps the ``n`` best. With no number and no side in the instruction every score is 0 and the
first samples are kept.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.data.schema import KEYPOINTS, OBJECT_Q
from policies.lm.instruction import parse_instruction, tolerance

SIDE_PENALTY = 2.0
"""Score added when the hand holds another side than the named one (in tolerance units)."""
WRONG_WAY_PENALTY = 4.0
"""Score added when the joint moves against the stated direction and no amount is stated."""
HOLD_UNIT_M = 0.01
"""The hold gap's unit in the score: 1 per centimetre beyond the grasp's reach."""
HOLD_STRIDE = 4
"""Every how many frames the hold gap is measured."""


def hold_gap(arrays: dict, obj, joint: int) -> float:
    """The largest distance, over the motion, from the moved part to the hand's nearest
    fingertip, at each frame's joint state, beyond the grasp's reach
    (:data:`~policies.lm.reach_constraint.REACH_M`), m (0: a fingertip stays on the part).

    Args:
        arrays: the proposal's dataset-format arrays (``keypoints`` (T, 21, 3), ``object_q``).
        obj: the articulated object.
        joint: the moved joint.
    """
    from policies.lm.reach_constraint import REACH_M, fingertip_distances

    kp = np.asarray(arrays[KEYPOINTS])[::HOLD_STRIDE]
    q = np.asarray(arrays[OBJECT_Q], dtype=np.float64)[::HOLD_STRIDE]
    part = obj.joints[int(joint)].part
    d = [float(fingertip_distances(kp[t : t + 1], obj, part, q[t])[0]) for t in range(len(kp))]
    return max(0.0, max(d) - REACH_M) if d else 0.0


def instruction_score(arrays: dict, instruction: str, obj, joint: int, q0: np.ndarray) -> float:
    """How far a proposal is from what its instruction says (0: consistent; lower is better).

    Args:
        arrays: the proposal's dataset-format arrays (``object_q`` (T, J), ``keypoints``).
        instruction: the instruction.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) joint values at the start.
    """
    from policies.lm.evaluation import grasp_side

    facts = parse_instruction(instruction)
    spec = obj.joints[int(joint)]
    lo, hi = (float(v) for v in obj.joint_ranges[int(joint)])
    start = float(q0[int(joint)])
    end = float(np.asarray(arrays[OBJECT_Q])[-1, int(joint)])
    score = 0.0
    targets = facts.targets(start, lo, hi)
    if targets:
        score += min(abs(end - t) for t in targets) / tolerance(spec.type)
    elif facts.direction is not None:
        moved = end - start
        opens = facts.direction == "open"
        if (moved < 0) if opens else (moved > 0):
            score += WRONG_WAY_PENALTY
    if facts.side is not None:
        got = grasp_side(np.asarray(arrays[KEYPOINTS]), obj, spec.part, np.asarray(q0))
        score += SIDE_PENALTY * float(got != facts.side)
    return score + hold_gap(arrays, obj, joint) / HOLD_UNIT_M
