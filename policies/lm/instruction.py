"""What an instruction states in numbers: the amount, whether it is a change or a target, the
direction words, and the category named.

A pooled sentence embedding carries amounts, directions and sides weakly (all-MiniLM-L6-v2 gives
cosine 0.984 between "... by 28 degrees." and "... by 30 degrees.", 0.77 between "left corner"
and "right corner"), so the language model reads the instruction twice: as the sentence encoder's
per-token states and as the :class:`InstructionFacts` parsed here (amount, form, direction words,
the side named), an input of its own (:func:`facts_vector`). The physics check scores whether
the joint reached the amount, so the amount must survive the text path exactly.

Forms understood (case-insensitive):

* a change: ``"... halfway, 45 degrees"``, ``"... by 12 centimetres"``, ``"move it 30 degrees"``;
* a target: ``"... to 86 degrees"``, ``"... to 20 cm"``;
* a limit: ``"... fully"``, ``"all the way"``, ``"completely"`` (to the open or closed limit);
* units: degrees (``deg``, ``°``), radians (``rad``), centimetres (``cm``), millimetres (``mm``),
  metres (``m``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.data.captions import LOCATION_PHRASES

FORMS: tuple[str, ...] = ("delta", "target", "limit")
"""How an instruction states how far: a change, a value to reach, or a joint limit."""

_UNITS: dict[str, tuple[str, float]] = {
    "degrees": ("revolute", math.pi / 180.0),
    "degree": ("revolute", math.pi / 180.0),
    "deg": ("revolute", math.pi / 180.0),
    "°": ("revolute", math.pi / 180.0),
    "radians": ("revolute", 1.0),
    "radian": ("revolute", 1.0),
    "rad": ("revolute", 1.0),
    "centimetres": ("prismatic", 0.01),
    "centimeters": ("prismatic", 0.01),
    "centimetre": ("prismatic", 0.01),
    "centimeter": ("prismatic", 0.01),
    "cm": ("prismatic", 0.01),
    "millimetres": ("prismatic", 0.001),
    "millimeters": ("prismatic", 0.001),
    "mm": ("prismatic", 0.001),
    "metres": ("prismatic", 1.0),
    "meters": ("prismatic", 1.0),
    "m": ("prismatic", 1.0),
}
_AMOUNT = re.compile(
    r"(?P<prep>\b(?:to|by|through)\s+)?(?P<num>\d+(?:\.\d+)?)\s*(?P<unit>"
    + "|".join(sorted((re.escape(u) for u in _UNITS), key=len, reverse=True))
    + r")(?![a-z])",
    re.IGNORECASE,
)
_LIMIT_WORDS = re.compile(
    r"\b(fully|completely|all the way|as far as it goes|until it stops)\b", re.IGNORECASE
)
_OPEN_WORDS = (
    "open",
    "unfold",
    "lift",
    "raise",
    "pull out",
    "slide out",
    "draw out",
    "spread",
    "tilt back",
    "roll out",
    "swing out",
)
_CLOSE_WORDS = (
    "close",
    "shut",
    "fold",
    "lower",
    "push in",
    "slide in",
    "push back in",
    "squeeze",
    "bring together",
    "roll in",
    "fold down",
    "fold in",
)
CATEGORY_WORDS: dict[str, str] = {
    **{c: c for c in CATEGORIES},
    "glasses": "eyeglasses",
    "spectacles": "eyeglasses",
    "notebook": "laptop",
    "cupboard": "cabinet",
    "drawer": "cabinet",
    "lid": "box",
}
"""Words that name a category (the category names themselves first, then synonyms)."""

_SIDE_PHRASES: dict[str, tuple[str, ...]] = {
    **LOCATION_PHRASES,
    "left": (*LOCATION_PHRASES["left"], "left side", "left end", "left corner", "left-hand"),
    "right": (*LOCATION_PHRASES["right"], "right side", "right end", "right corner", "right-hand"),
    "centre": (*LOCATION_PHRASES["centre"], "center", "the middle"),
}
"""Phrases that say where to hold (the captions' location phrases first); "palm facing left"
and "fingers pointing left" say which way the hand faces, not where it holds."""
FACTS_DIM = 15
"""Width of :func:`facts_vector`."""


@dataclass(frozen=True)
class InstructionFacts:
    """The numbers an instruction states.

    Attributes:
        amount: the stated value in SI units (rad or m), or ``None``.
        joint_type: the unit's joint type (``"revolute"`` for angles, ``"prismatic"`` for
            lengths), or ``None``.
        form: ``"delta"``, ``"target"`` or ``"limit"`` (see :data:`FORMS`), or ``None``.
        direction: ``"open"`` or ``"close"`` when the words say so unambiguously, else ``None``.
        category: the category the words name, or ``None``.
        side: ``"left"``, ``"right"`` or ``"centre"`` when the words name where to hold, else
            ``None``.
    """

    amount: float | None
    joint_type: str | None
    form: str | None
    direction: str | None
    category: str | None
    side: str | None = None

    def targets(self, start: float, lo: float, hi: float) -> tuple[float, ...]:
        """The joint values the instruction can mean from ``start`` (rad or m), best first.

        A target or a limit gives one value. A change ("by 40 degrees") gives the values the
        amount reaches either way that lie within the range (widened by :func:`tolerance`): one
        when only one way fits, whatever the verb says ("lift" opens a screen from low, closes
        it past upright); the verb's way when both fit and the words say; both when they do not.

        Args:
            start: the moved joint's current value.
            lo: its closed limit.
            hi: its open limit.
        """
        if self.form == "target" and self.amount is not None:
            return (float(np.clip(self.amount, lo, hi)),)
        if self.form == "limit":
            ends = {"close": (lo,), "open": (hi,)}.get(self.direction or "", (hi, lo))
            return tuple(float(e) for e in ends)
        if self.form != "delta" or self.amount is None:
            return ()
        slack = tolerance(self.joint_type or "revolute")
        ways = {"open": start + self.amount, "close": start - self.amount}
        fits = [w for w, v in ways.items() if lo - slack <= v <= hi + slack]
        if len(fits) == 2 and self.direction is not None:
            fits = [self.direction]
        elif not fits and self.direction is not None:
            fits = [self.direction]
        return tuple(float(np.clip(ways[w], lo, hi)) for w in fits)

    def delta(self, start: float, lo: float, hi: float) -> float | None:
        """The joint change the instruction asks for from ``start`` (rad or m; signed).

        Args:
            start: the moved joint's current value.
            lo: its closed limit.
            hi: its open limit.

        Returns:
            The one value of :meth:`targets` minus ``start``; ``None`` when the instruction
            states no amount or can mean either way.
        """
        t = self.targets(start, lo, hi)
        return t[0] - start if len(t) == 1 else None

    def motion_sign(self, start: float, lo: float, hi: float) -> float | None:
        """Which way the instruction moves the joint from ``start``: +1 (its value grows,
        opening), -1 (it shrinks, closing), or ``None`` when the words leave it open.

        The one target's side of ``start`` when the amount gives one (:meth:`targets`), else
        the verb's direction.

        Args:
            start: the moved joint's current value.
            lo: its closed limit.
            hi: its open limit.
        """
        ask = self.delta(start, lo, hi)
        if ask is not None and ask != 0.0:
            return float(np.sign(ask))
        if ask is None and self.targets(start, lo, hi):
            return None  # an amount either way
        return {"open": 1.0, "close": -1.0}.get(self.direction or "")


def tolerance(joint_type: str) -> float:
    """The amount tolerance of a joint type: 5 degrees (revolute) or 1 cm (prismatic)."""
    return math.radians(5.0) if joint_type == "revolute" else 0.01


def _words_present(text: str, words: tuple[str, ...]) -> bool:
    return any(re.search(rf"\b{re.escape(w)}\b", text) for w in words)


def phrases_said(text: str, pairs) -> list:
    """The keys of ``(phrase, key)`` pairs whose phrase occurs in ``text`` as whole words,
    each once: the longest phrases are matched first and taken out, so a shorter phrase inside
    a longer one ("top" in "top edge") is not read again."""
    said: list = []
    for phrase, key in sorted(pairs, key=lambda t: -len(t[0])):
        pattern = rf"\b{re.escape(phrase)}\b"
        if re.search(pattern, text):
            if key not in said:
                said.append(key)
            text = re.sub(pattern, " ", text)
    return said


def parse_instruction(text: str) -> InstructionFacts:
    """Parses the amount, its form, the direction and the category of an instruction.

    >>> parse_instruction("Open the laptop's screen to 86 degrees.")
    InstructionFacts(amount=1.5009..., joint_type='revolute', form='target', direction='open',
    category='laptop')
    """
    low = text.lower()
    amount = joint_type = form = None
    m = _AMOUNT.search(low)
    if m is not None:
        joint_type, scale = _UNITS[m.group("unit").lower()]
        amount = float(m.group("num")) * scale
        form = "target" if (m.group("prep") or "").strip() == "to" else "delta"
    elif _LIMIT_WORDS.search(low):
        form = "limit"
    opens, closes = _words_present(low, _OPEN_WORDS), _words_present(low, _CLOSE_WORDS)
    direction = "open" if opens and not closes else "close" if closes and not opens else None
    category = None
    for word, cat in CATEGORY_WORDS.items():
        if re.search(rf"\b{re.escape(word)}('s|s)?\b", low):
            category = cat
            break
    sides = [n for n, words in _SIDE_PHRASES.items() if _words_present(low, words)]
    side = sides[0] if len(sides) == 1 else None
    return InstructionFacts(amount, joint_type, form, direction, category, side)


def facts_vector(
    facts: InstructionFacts, start: float, lo: float, hi: float, revolute: bool
) -> np.ndarray:
    """The instruction's numbers as the language model's input, (:data:`FACTS_DIM`,) float32.

    Amounts are in the joint's units (rad; prismatic values in units of 10 cm, so both are near
    unit scale), with Fourier features of the asked magnitude so that nearby amounts stay apart.
    A change ("halfway, 45 degrees") gives its magnitude only: its sign depends on verbs whose
    meaning depends on the part ("lower" closes a screen and opens a dishwasher door), which the
    model reads from the sentence's tokens and the object. A target or a limit also gives the
    signed change from ``start``.

    Args:
        facts: the parsed instruction.
        start: the moved joint's value at the start, rad or m.
        lo: its closed limit.
        hi: its open limit.
        revolute: whether the moved joint is revolute.
    """
    unit = 1.0 if revolute else 0.1
    signed = facts.delta(start, lo, hi) if facts.form in ("target", "limit") else None
    if signed is not None:
        mag = abs(signed) / unit
    elif facts.amount is not None:
        mag = facts.amount / unit
    else:
        mag = 0.0
    s = (signed or 0.0) / unit
    feats = [
        float(facts.amount is not None or facts.form == "limit"),
        float(signed is not None),
        s,
        mag,
        float(facts.form == "target"),
        float(facts.form == "limit"),
        float(facts.direction == "open"),
        float(facts.direction == "close"),
    ]
    feats += [math.sin(2.0 * mag), math.cos(2.0 * mag), math.sin(6.0 * mag), math.cos(6.0 * mag)]
    feats += [float(facts.side == s) for s in ("left", "right", "centre")]
    return np.asarray(feats, dtype=np.float32)
