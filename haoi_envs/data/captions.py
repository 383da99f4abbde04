"""Captions and instructions that say what a manipulation sequence actually does.

Every word is computed from the sequence's numbers, never assumed from the task name:

* the action and its direction from the sign of the joint change, the joint type, the part noun
  and (when given) the grasp point's displacement: a screen or lid that goes up is lifted or
  raised, a dishwasher door that goes down is pulled down, a drawer pulls out or pushes in, a
  temple unfolds or folds;
* how far: degrees or centimetres, and an amount word from the fraction of the joint range moved
  (:data:`AMOUNT_LEVELS`: "slightly" < 0.2 <= "partway" < 0.4 <= "halfway" < 0.6 <= "most of the
  way" < 0.85 <= "all the way");
* the part (its noun) and where the hand holds it: the grasp region's label plus left / right /
  centre from the grasp point's position across the part;
* the wrist orientation: which way the palm faces and the fingers point, relative to the object.

Two forms, as in the paper: a caption (a third-person description) and an instruction (a directive
from an instructor to an executor: "Could you ...", "Please ...", "Grab the ... and ..."). Templates
and synonyms are chosen by a seed, so the 200 sequences of one instance read differently.

Directions are the object's own: its front faces ``front`` (default +x, toward the user, as in
``haoi_envs.objects.articulated_object``), up is +z, and left and right are as a person facing out
of the front would name them: ``left = up x front`` = +y. This matches the objects' own names
(``screen_corner_left`` lies at +y; the eyeglasses' left temple is the wearer's left).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from haoi_envs.constants import JOINT_TYPES
from haoi_envs.errors import InvalidArgumentError, check_choice

UP = (0.0, 0.0, 1.0)
DEFAULT_FRONT = (1.0, 0.0, 0.0)
"""Direction the object's front faces, in the object frame (toward the user)."""

AMOUNT_LEVELS: tuple[tuple[float, str, tuple[str, ...]], ...] = (
    (0.2, "slightly", ("slightly", "a little", "just a bit")),
    (0.4, "partway", ("partway", "part of the way", "a short way")),
    (0.6, "halfway", ("halfway", "about half of the way", "roughly halfway")),
    (0.85, "most", ("most of the way", "a long way", "a good distance")),
    (math.inf, "full", ("all the way", "fully", "completely")),
)
"""(upper bound of the moved fraction of the range, level name, phrases) per amount level."""

SIDE_THRESHOLD = 1.0 / 3.0
"""Grasp points in the outer third of the part's width (either side) are "left" or "right"."""
MIN_SIDE_WIDTH = 0.02
"""Parts narrower than this across (m) are always held "in the middle"."""
LIMIT_TOLERANCE = 0.02
"""A joint within this fraction of its range from a limit counts as at that limit."""
MOTION_DOMINANCE = 0.75
"""A displacement counts as "up", "down", "toward" or "away" when this share of it lies along."""

LOCATION_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("on the left", "near the left end", "toward the left side", "on the left-hand side"),
    "right": (
        "on the right",
        "near the right end",
        "toward the right side",
        "on the right-hand side",
    ),
    "centre": ("in the middle", "at the centre", "near the middle", "in the centre"),
}
"""Phrases per location; the words "left", "right", "middle"/"centre" appear only in their own."""

PALM_SHORT: dict[str, tuple[str, ...]] = {
    "down": ("palm down", "palm facing down"),
    "up": ("palm up", "palm facing up"),
    "back": ("palm facing the object", "palm turned inward"),
    "front": ("palm facing outward", "palm turned toward the front"),
    "left": ("palm facing left", "palm turned to the left"),
    "right": ("palm facing right", "palm turned to the right"),
}
"""Short phrases per palm direction (the palm normal's dominant axis)."""

PALM_WITH: dict[str, tuple[str, ...]] = {
    "down": ("with the palm facing down", "with the palm turned downward", "with its palm down"),
    "up": ("with the palm facing up", "with the palm turned upward", "with its palm up"),
    "back": ("with the palm facing the object", "with the palm turned inward",
             "with its palm toward the object"),
    "front": ("with the palm facing outward", "with the palm turned toward the front",
              "with its palm facing out"),
    "left": ("with the palm facing left", "with the palm turned to the left",
             "with its palm to the left"),
    "right": ("with the palm facing right", "with the palm turned to the right",
              "with its palm to the right"),
}  # fmt: skip
"""Prepositional phrases per palm direction."""

FINGER_PHRASES: dict[str, str] = {
    "down": "the fingers pointing down",
    "up": "the fingers pointing up",
    "front": "the fingers pointing toward the front",
    "back": "the fingers pointing toward the back",
    "left": "the fingers pointing left",
    "right": "the fingers pointing right",
}
"""Finger direction phrases (added to some palm phrases)."""

# Verbs: (head, particle). "pull out" -> head "pull", particle "out": "pull the drawer out".
_GENERIC_VERBS = {
    ("revolute", "open"): (("open", ""), ("swing", "open")),
    ("revolute", "close"): (("close", ""), ("swing", "shut"), ("shut", "")),
    ("prismatic", "open"): (("pull", "out"), ("slide", "out"), ("draw", "out"), ("open", "")),
    ("prismatic", "close"): (("push", "in"), ("slide", "in"), ("push", "back in"), ("close", "")),
}
_NOUN_VERBS = {
    ("screen", "open"): (("open", ""), ("tilt", "back"), ("flip", "open")),
    ("screen", "close"): (("close", ""), ("fold", "down"), ("shut", "")),
    ("lid", "open"): (("open", ""), ("flip", "open"), ("swing", "open")),
    ("lid", "close"): (("close", ""), ("shut", ""), ("swing", "shut")),
    ("arm", "open"): (("open", ""), ("swing", "open"), ("flip", "open")),
    ("arm", "close"): (("close", ""), ("press", "shut"), ("shut", "")),
    ("door", "open"): (("open", ""), ("swing", "open"), ("pull", "open")),
    ("door", "close"): (("close", ""), ("swing", "shut"), ("push", "shut")),
    ("temple", "open"): (("unfold", ""), ("open", ""), ("swing", "out")),
    ("temple", "close"): (("fold", ""), ("fold", "in"), ("close", "")),
    ("blade", "open"): (("open", ""), ("spread", ""), ("swing", "open")),
    ("blade", "close"): (("close", ""), ("bring", "together"), ("squeeze", "shut")),
    ("handle", "open"): (("open", ""), ("spread", ""), ("swing", "open")),
    ("handle", "close"): (("close", ""), ("squeeze", "shut"), ("bring", "together")),
    ("drawer", "open"): (("pull", "out"), ("slide", "out"), ("draw", "out"), ("open", "")),
    ("drawer", "close"): (("push", "in"), ("slide", "in"), ("push", "shut"), ("close", "")),
    ("rack", "open"): (("pull", "out"), ("slide", "out"), ("roll", "out")),
    ("rack", "close"): (("push", "in"), ("slide", "in"), ("roll", "in"), ("push", "back in")),
}
_MOTION_VERBS = {
    "up": (("lift", ""), ("raise", ""), ("lift", "up")),
    "down": (("lower", ""), ("push", "down"), ("pull", "down")),
    "toward": (("pull", ""), ("pull", "forward")),
    "away": (("push", ""), ("push", "away")),
}
_IRREGULAR = {
    "swing": ("swings", "swung"),
    "shut": ("shuts", "shut"),
    "draw": ("draws", "drawn"),
    "spread": ("spreads", "spread"),
    "bring": ("brings", "brought"),
    "slide": ("slides", "slid"),
    "push": ("pushes", "pushed"),
    "press": ("presses", "pressed"),
    "squeeze": ("squeezes", "squeezed"),
    "raise": ("raises", "raised"),
    "close": ("closes", "closed"),
}
_LIMIT_CLAUSES = {
    "open": ("until it is fully open", "until it stops", "as far as it goes"),
    "close": ("until it stops", "until it is fully closed", "until it closes completely"),
}

CAPTION_TEMPLATES: tuple[str, ...] = (
    "The hand grips {the_part} by the {label} {loc} {palm_with} and {verb3_it} {amount}, {value}.",
    "Holding the {noun} by its {label} {loc}, {palm_with}, the hand {verb3_it} {amount}, {value}.",
    "A hand {verb3_part} {amount}, {value}, gripping the {label} {loc} {palm_with}.",
    "{Palm_short}, the hand takes the {noun}'s {label} {loc} and {verb3_it} {amount}, {value}.",
    "{The_part} is {verbpp} {amount} ({value}) by a hand that holds its {label} {loc} {palm_with}.",
    "Grasping the {label} of {the_part} {loc}, {palm_short}, the hand {verb3_it} {amount} "
    "({value}).",
    "The {noun} is held at the {label} {loc} {palm_with} and {verbpp} {amount}, {value}.",
    "The hand reaches the {label} {loc}, wraps its fingers round it {palm_with}, and {verb3_part} "
    "{amount}, {value}.",
)
"""Caption templates (third person)."""

INSTRUCTION_TEMPLATES: tuple[str, ...] = (
    "Could you {verb_part} {amount}, {value}? Hold it by the {label} {loc}, {palm_you}.",
    "Please {verb_part} {amount}, {value}, holding the {label} {loc} {palm_you}.",
    "Grab the {noun} by the {label} {loc} and {verb_it} {amount}, {value}.",
    "Take hold of the {label} {loc} of the {noun} {palm_you} and {verb_it} {amount}, {value}.",
    "Could you grip the {noun}'s {label} {loc} {palm_you} and {verb_it} {amount} ({value})?",
    "Please grasp {the_part} at the {label} {loc} and {verb_it} {amount} ({value}).",
    "Grab the {label} {loc}, {palm_you_short}, then {verb_part} {amount}, {value}.",
    "I need the {noun} {verbpp} {amount}: hold its {label} {loc} {palm_you} and move it {value}.",
)
"""Instruction templates (an instructor speaking to an executor)."""


@dataclass(frozen=True)
class MotionFacts:
    """Plain values that describe one manipulation, all a caption needs.

    Attributes:
        category: object category, e.g. ``"laptop"``.
        part_noun: the moved and grasped part, e.g. ``"screen"`` (may carry a side: "left temple").
        joint_type: ``"revolute"`` or ``"prismatic"``.
        start: moved joint value at the start, rad or m.
        end: moved joint value at the end (what was reached), rad or m.
        joint_range: (lo, hi) of the moved joint, rad or m; q = lo is closed.
        region_label: the grasp region's caption label, e.g. ``"front edge"``.
        grasp_point: (3,) grasp point at the start, object frame, m.
        part_bounds: (2, 3) axis-aligned bounds of the grasped part at the start, object frame, m.
        hand_rot: (3,) wrist orientation at the grasp, axis-angle in the object frame, rad.
        motion: (3,) displacement of the grasp point from start to end, object frame, m, or
            ``None`` (then no up/down/push/pull verbs are used).
        front: (3,) direction the object's front faces, object frame (module docstring).
    """

    category: str
    part_noun: str
    joint_type: str
    start: float
    end: float
    joint_range: tuple[float, float]
    region_label: str
    grasp_point: tuple[float, float, float]
    part_bounds: tuple[tuple[float, float, float], tuple[float, float, float]]
    hand_rot: tuple[float, float, float]
    motion: tuple[float, float, float] | None = None
    front: tuple[float, float, float] = DEFAULT_FRONT

    def __post_init__(self) -> None:
        check_choice("joint type", self.joint_type, JOINT_TYPES)
        lo, hi = (float(v) for v in self.joint_range)
        if not hi > lo:
            raise InvalidArgumentError(f"joint_range must have hi > lo, got {self.joint_range}")
        for name, shape in (("grasp_point", (3,)), ("part_bounds", (2, 3)), ("hand_rot", (3,)),
                            ("front", (3,))):  # fmt: skip
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape or not np.isfinite(a).all():
                raise InvalidArgumentError(
                    f"{name} must be a finite array of shape {shape}, got {np.shape(a)}"
                )
        if self.motion is not None and np.asarray(self.motion).shape != (3,):
            raise InvalidArgumentError(f"motion must have shape (3,), got {np.shape(self.motion)}")
        if not (math.isfinite(self.start) and math.isfinite(self.end)):
            raise InvalidArgumentError(
                f"start and end must be finite, got {self.start}, {self.end}"
            )

    @property
    def delta(self) -> float:
        """Joint change ``end - start``, rad or m (positive opens)."""
        return float(self.end) - float(self.start)

    @property
    def direction(self) -> str:
        """``"open"`` when the joint value increased, else ``"close"``."""
        return direction_of(self.delta)

    @property
    def fraction(self) -> float:
        """Moved fraction of the joint range, in [0, 1]."""
        lo, hi = self.joint_range
        return min(abs(self.delta) / (float(hi) - float(lo)), 1.0)


# ---------------------------------------------------------------------------- the pieces
def direction_of(delta: float) -> str:
    """``"open"`` for a positive joint change (q increases opening), ``"close"`` otherwise."""
    return "open" if delta > 0 else "close"


def amount_level(fraction: float) -> str:
    """Amount level name (:data:`AMOUNT_LEVELS`) of a moved fraction of the joint range."""
    for bound, name, _ in AMOUNT_LEVELS:
        if fraction < bound:
            return name
    return AMOUNT_LEVELS[-1][1]


def amount_phrases(level: str) -> tuple[str, ...]:
    """The phrases of one amount level."""
    for _, name, phrases in AMOUNT_LEVELS:
        if name == level:
            return phrases
    raise InvalidArgumentError(
        f"unknown amount level {level!r}; valid: {[n for _, n, _ in AMOUNT_LEVELS]}"
    )


def format_amount(joint_type: str, delta: float) -> str:
    """The size of a joint change: ``"45 degrees"`` or ``"12 centimetres"`` (``"2.5 ..."``)."""
    check_choice("joint type", joint_type, JOINT_TYPES)
    if joint_type == "revolute":
        deg = abs(math.degrees(delta))
        return f"{deg:.0f} degrees" if deg >= 1.5 else f"{deg:.1f} degrees"
    cm = abs(100.0 * delta)
    return f"{cm:.0f} centimetres" if cm >= 3.0 else f"{cm:.1f} centimetres"


def _frame(front) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit front (horizontal), left and up vectors of the object."""
    up = np.asarray(UP)
    f = np.asarray(front, dtype=np.float64)
    f = f - up * (f @ up)
    n = np.linalg.norm(f)
    if n < 1e-9:
        raise InvalidArgumentError(f"front must not be vertical, got {tuple(front)}")
    f = f / n
    return f, np.cross(up, f), up


def location_of(grasp_point, part_bounds, front=DEFAULT_FRONT) -> str:
    """Where across the part the grasp point lies (the object's own left and right).

    Args:
        grasp_point: (3,) object frame, m.
        part_bounds: (2, 3) axis-aligned bounds of the part, object frame, m.
        front: (3,) direction the object's front faces.

    Returns:
        ``"left"``, ``"right"`` or ``"centre"``.
    """
    _, left, _ = _frame(front)
    b = np.asarray(part_bounds, dtype=np.float64)
    corners = np.array(
        [[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    s = corners @ left
    lo, hi = float(s.min()), float(s.max())
    if hi - lo < MIN_SIDE_WIDTH:
        return "centre"
    u = (float(np.asarray(grasp_point, dtype=np.float64) @ left) - lo) / (hi - lo)
    if u > 1.0 - SIDE_THRESHOLD:
        return "left"
    if u < SIDE_THRESHOLD:
        return "right"
    return "centre"


def _dominant(v: np.ndarray, front) -> str:
    """Which of up/down/front/back/left/right a vector points to most."""
    f, left, up = _frame(front)
    comps = {"up": v @ up, "down": -(v @ up), "front": v @ f, "back": -(v @ f),
             "left": v @ left, "right": -(v @ left)}  # fmt: skip
    return max(comps, key=comps.__getitem__)


def wrist_orientation(hand_rot, front=DEFAULT_FRONT) -> tuple[str, str]:
    """Which way the palm faces and the fingers point.

    The hand frame (``haoi_envs.constants``): +x toward the fingers, +z out of the back of the
    hand, so the palm normal is -z.

    Args:
        hand_rot: (3,) wrist orientation, axis-angle in the object frame, rad.
        front: (3,) direction the object's front faces.

    Returns:
        ``(palm, fingers)``, each one of up, down, front, back, left, right.
    """
    R = Rotation.from_rotvec(np.asarray(hand_rot, dtype=np.float64)).as_matrix()
    palm = _dominant(-R[:, 2], front)
    fingers = _dominant(R[:, 0], front)
    return palm, fingers


def motion_direction(motion, front=DEFAULT_FRONT) -> str | None:
    """``"up"``, ``"down"``, ``"toward"`` (out of the front, toward the user), ``"away"`` or
    ``None`` (no clear direction)."""
    if motion is None:
        return None
    v = np.asarray(motion, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if n < 1e-4:
        return None
    f, _, up = _frame(front)
    v = v / n
    if abs(v @ up) >= MOTION_DOMINANCE:
        return "up" if v @ up > 0 else "down"
    if abs(v @ f) >= MOTION_DOMINANCE:
        return "toward" if v @ f > 0 else "away"
    return None


def action_verbs(joint_type: str, direction: str, part_noun: str, motion_dir: str | None = None
                 ) -> tuple[tuple[str, str], ...]:  # fmt: skip
    """Verbs (head, particle) that fit a motion, e.g. ``("pull", "out")``.

    Args:
        joint_type: ``"revolute"`` or ``"prismatic"``.
        direction: ``"open"`` or ``"close"``.
        part_noun: the part's noun (its last word is used: "left temple" -> "temple").
        motion_dir: the grasp point's dominant displacement (:func:`motion_direction`).
    """
    check_choice("joint type", joint_type, JOINT_TYPES)
    check_choice("direction", direction, ("open", "close"))
    noun = part_noun.split()[-1] if part_noun.strip() else part_noun
    verbs = list(_NOUN_VERBS.get((noun, direction), _GENERIC_VERBS[(joint_type, direction)]))
    if motion_dir is not None:
        verbs.extend(_MOTION_VERBS[motion_dir])
    return tuple(dict.fromkeys(verbs))


_VOWELS = "aeiou"


def conjugate(head: str) -> tuple[str, str]:
    """Third person singular and past participle of a verb head ("flip" -> "flips", "flipped").

    A one-syllable head that ends in one vowel and one consonant doubles the consonant before
    "-ed" ("flip", "grip", "tug"); "w", "x" and "y" never double.
    """
    if head in _IRREGULAR:
        return _IRREGULAR[head]
    third = head + ("es" if head.endswith(("sh", "ch", "ss", "x")) else "s")
    if head.endswith("e"):
        pp = head + "d"
    elif (
        len(head) >= 3
        and head[-1] not in _VOWELS + "wxy"
        and head[-2] in _VOWELS
        and head[-3] not in _VOWELS
        and sum(ch in _VOWELS for ch in head) == 1
    ):
        pp = head + head[-1] + "ed"
    else:
        pp = head + "ed"
    return third, pp


def _phrase(head: str, particle: str, obj: str | None, third: bool = False) -> str:
    """``head obj particle`` ("pull the drawer out"); participle form when ``obj`` is None."""
    if obj is None:
        words = [conjugate(head)[1]]
    else:
        words = [conjugate(head)[0] if third else head, obj]
    if particle:
        words.append(particle)
    return " ".join(words)


def _possessive(category: str, noun: str) -> str:
    owner = f"{category}'" if category.endswith("s") else f"{category}'s"
    return f"the {owner} {noun}"


# ---------------------------------------------------------------------------- sentences
def _slots(facts: MotionFacts, rng: random.Random) -> dict:
    direction = facts.direction
    mdir = motion_direction(facts.motion, facts.front)
    head, particle = rng.choice(action_verbs(facts.joint_type, direction, facts.part_noun, mdir))
    lo, hi = (float(v) for v in facts.joint_range)
    tol = LIMIT_TOLERANCE * (hi - lo)
    at_limit = (direction == "close" and facts.end <= lo + tol) or (
        direction == "open" and facts.end >= hi - tol
    )
    level = amount_level(facts.fraction)
    if at_limit and level != "full":
        amount = rng.choice(_LIMIT_CLAUSES[direction])
        level = "limit"
    else:
        amount = rng.choice(amount_phrases(level))
    size = format_amount(facts.joint_type, facts.delta)
    preps = ("by", "by about", "through") if facts.joint_type == "revolute" else ("by", "by about")
    value = f"{rng.choice(preps)} {size}"
    side = location_of(facts.grasp_point, facts.part_bounds, facts.front)
    loc = rng.choice(LOCATION_PHRASES[side])
    palm_dir, finger_dir = wrist_orientation(facts.hand_rot, facts.front)
    palm_short = rng.choice(PALM_SHORT[palm_dir])
    palm_with = rng.choice(PALM_WITH[palm_dir])
    if rng.random() < 0.4 and finger_dir != palm_dir:
        palm_with = f"{palm_with} and {FINGER_PHRASES[finger_dir]}"
    palm_you = palm_with.replace("the palm", "your palm").replace("its palm", "your palm")
    palm_you = palm_you.replace("the fingers", "your fingers")
    noun = facts.part_noun
    the_part = rng.choice((f"the {facts.category} {noun}", _possessive(facts.category, noun),
                           f"the {noun} of the {facts.category}", f"the {noun}"))  # fmt: skip
    return {
        "_verb": (head, particle),
        "_level": level,
        "verb_it": _phrase(head, particle, "it"),
        "verb_part": _phrase(head, particle, the_part),
        "verb3_it": _phrase(head, particle, "it", third=True),
        "verb3_part": _phrase(head, particle, the_part, third=True),
        "verbpp": _phrase(head, particle, None),
        "amount": amount,
        "value": value,
        "loc": loc,
        "label": facts.region_label,
        "noun": noun,
        "the_part": the_part,
        "The_part": the_part[0].upper() + the_part[1:],
        "palm_with": palm_with,
        "palm_short": palm_short,
        "Palm_short": palm_short[0].upper() + palm_short[1:],
        "palm_you": palm_you,
        "palm_you_short": "your " + palm_short,
    }


def _fill(template: str, slots: dict) -> str:
    text = " ".join(template.format(**slots).split())
    return text[0].upper() + text[1:]


@dataclass(frozen=True)
class Description:
    """A caption, its instruction, and the words chosen for them.

    Attributes:
        caption: third-person description.
        instruction: directive from an instructor to an executor.
        verbs: the verb phrases used in the caption and the instruction, e.g. ``("pull", "out")``.
        direction: ``"open"`` or ``"close"`` (sign of the joint change).
        amount_level: level name from :data:`AMOUNT_LEVELS` (``"limit"`` when the sentence says
            the joint went to its limit instead).
        location: ``"left"``, ``"right"`` or ``"centre"``.
        palm: palm direction; fingers: finger direction (up, down, front, back, left, right).
    """

    caption: str
    instruction: str
    verbs: tuple[tuple[str, str], tuple[str, str]]
    direction: str
    amount_level: str
    location: str
    palm: str
    fingers: str


def describe(facts: MotionFacts, seed: int = 0) -> Description:
    """The caption and the instruction of one manipulation (templates and synonyms by seed)."""
    rng_c = random.Random(_mix(seed, 1))
    slots_c = _slots(facts, rng_c)
    text_c = _fill(rng_c.choice(CAPTION_TEMPLATES), slots_c)
    rng_i = random.Random(_mix(seed, 2))
    slots_i = _slots(facts, rng_i)
    text_i = _fill(rng_i.choice(INSTRUCTION_TEMPLATES), slots_i)
    palm, fingers = wrist_orientation(facts.hand_rot, facts.front)
    return Description(
        caption=text_c,
        instruction=text_i,
        verbs=(slots_c["_verb"], slots_i["_verb"]),
        direction=facts.direction,
        amount_level=slots_c["_level"],
        location=location_of(facts.grasp_point, facts.part_bounds, facts.front),
        palm=palm,
        fingers=fingers,
    )


def caption(facts: MotionFacts, seed: int = 0) -> str:
    """A third-person description of the manipulation (template and synonyms chosen by seed)."""
    return describe(facts, seed).caption


def instruction(facts: MotionFacts, seed: int = 0) -> str:
    """The manipulation as a directive from an instructor to an executor."""
    return describe(facts, seed).instruction


def _mix(seed: int, stream: int) -> int:
    return (int(seed) * 1_000_003 + stream * 7_919) & 0xFFFFFFFF
