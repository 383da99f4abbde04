"""The hand orientation an instruction names, kept when the grasp is decoded.

The captions say which way the palm faces and, in some, which way the fingers point
("with the palm facing the object and the fingers pointing down";
:func:`haoi_envs.data.captions.wrist_orientation`: the palm normal's and the finger direction's
dominant axis in the object's frame). Like the side and the region, the orientation is carried
by the grasp keyframe's <g>, and a draw can take the other one: on the 700 greedy proposals of
the imitation benchmark's train tasks, the first frame's fingers pointed the way the words said
in 9 of 18 dishwasher and 7 of 24 stapler instructions that said it (a hand turned about its
palm holds the same point with the wrist a hand's length away). The decoder keeps the named
orientation with the side and the region (:func:`policies.lm.decode_rules.where_mask`): in
``benchmarks/bench_lm.py``'s region section, the first frame of one sample faced the named
way in 84 of 85 test instructions that name one, against 61 with the orientation free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haoi_envs.data.captions import FINGER_PHRASES, PALM_SHORT, PALM_WITH, wrist_orientation
from policies.lm.instruction import phrases_said


@dataclass(frozen=True)
class HandOrientation:
    """Which way an instruction says the hand faces.

    Attributes:
        palm: the palm normal's direction (up, down, front, back, left, right) or ``None``.
        fingers: the fingers' direction (the same six) or ``None``.
    """

    palm: str | None = None
    fingers: str | None = None

    @property
    def named(self) -> bool:
        """Whether the words name either."""
        return self.palm is not None or self.fingers is not None


def _normalised(instruction: str) -> str:
    """Lower case, with "your palm" / "its palm" read as "the palm" (and the same for the
    fingers), as the captions' second-person and possessive forms are built."""
    low = instruction.lower()
    for who in ("your", "its"):
        low = low.replace(f"{who} palm", "the palm").replace(f"{who} fingers", "the fingers")
    return low


def _phrases(table: dict[str, tuple[str, ...]]) -> list[tuple[str, str]]:
    """(normalised phrase, direction) pairs."""
    return sorted({(_normalised(p), d) for d, ps in table.items() for p in ps})


_PALM = _phrases({d: PALM_WITH[d] + PALM_SHORT[d] for d in PALM_WITH})
_FINGERS = _phrases({d: (p,) for d, p in FINGER_PHRASES.items()})


def _said(low: str, pairs: list[tuple[str, str]]) -> str | None:
    """The one direction whose phrases occur in ``low`` (``None``: none, or several)."""
    said = phrases_said(low, pairs)
    return said[0] if len(said) == 1 else None


def named_orientation(instruction: str) -> HandOrientation:
    """The palm and finger directions the instruction says (each ``None`` when not said, or
    said two ways).

    Examples:
        >>> named_orientation("Pull the door open with your palm facing the object.").palm
        'back'
        >>> named_orientation("Palm up and the fingers pointing left, lift it.").fingers
        'left'
    """
    low = _normalised(instruction)
    return HandOrientation(_said(low, _PALM), _said(low, _FINGERS))


def hand_orientations(hand_rot: np.ndarray) -> list[tuple[str, str]]:
    """(palm, fingers) directions of each hand, read as the captions read them
    (:func:`haoi_envs.data.captions.wrist_orientation`, the objects' default front).

    Args:
        hand_rot: (N, 3) wrist rotations, axis-angle in the object frame, rad.

    Returns:
        N (palm, fingers) pairs, each one of up, down, front, back, left, right.
    """
    rot = np.asarray(hand_rot, dtype=np.float64).reshape(-1, 3)
    # The captions are written against the objects' default front (haoi_envs.data.synthesis
    # passes none), so the hands are read against it too.
    return [wrist_orientation(r) for r in rot]


def orientation_held(hand_rot: np.ndarray, named: HandOrientation) -> np.ndarray:
    """(N,) bool: each hand faces the way ``named`` says (a direction not said holds)."""
    got = hand_orientations(hand_rot)
    return np.asarray(
        [named.palm in (None, p) and named.fingers in (None, f) for p, f in got], dtype=bool
    )
