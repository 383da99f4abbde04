"""Captions say what the numbers say: direction, amount, part, grasp location, wrist; diversity."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from haoi_envs.data.captions import (
    AMOUNT_LEVELS,
    LOCATION_PHRASES,
    PALM_SHORT,
    PALM_WITH,
    MotionFacts,
    action_verbs,
    amount_level,
    caption,
    conjugate,
    describe,
    format_amount,
    instruction,
    location_of,
    wrist_orientation,
)
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError

SCREEN_BOUNDS = ((-0.12, -0.16, 0.02), (0.12, 0.16, 0.03))  # a laptop screen lying closed, m
RANGE = (0.0, 2.6)
CLOSE_WORDS = r"\b(close|closes|closed|shut|shuts|lower|lowers|lowered|fold|folds|folded)\b"
OPEN_WORDS = r"\b(open|opens|opened|lift|lifts|lifted|raise|raises|raised|unfold|unfolds)\b"


def screen(start=0.0, end=1.3, y=0.0, rot=(0.0, 0.0, 0.0), **kw) -> MotionFacts:
    args = dict(category="laptop", part_noun="screen", joint_type="revolute", start=start,
                end=end, joint_range=RANGE, region_label="front edge",
                grasp_point=(0.12, y, 0.03), part_bounds=SCREEN_BOUNDS, hand_rot=rot)  # fmt: skip
    args.update(kw)
    return MotionFacts(**args)


def drawer(start=0.0, end=0.2, **kw) -> MotionFacts:
    args = dict(category="cabinet", part_noun="drawer", joint_type="prismatic", start=start,
                end=end, joint_range=(0.0, 0.4), region_label="handle",
                grasp_point=(0.25, 0.0, 0.5), part_bounds=((-0.2, -0.2, 0.4), (0.25, 0.2, 0.6)),
                hand_rot=(0.0, -math.pi / 2, 0.0), motion=(end - start, 0.0, 0.0))  # fmt: skip
    args.update(kw)
    return MotionFacts(**args)


def _verb_in(text: str, head: str, particle: str) -> bool:
    forms = "|".join(re.escape(f) for f in {head, *conjugate(head)})
    pat = rf"\b({forms})\b" + (rf".*\b{re.escape(particle)}\b" if particle else "")
    return re.search(pat, text) is not None


@pytest.mark.parametrize("seed", range(40))
def test_direction_word_follows_the_sign_of_the_joint_change(seed):
    up = describe(screen(0.0, 1.2), seed)
    down = describe(screen(1.9, 0.8), seed)
    assert up.direction == "open" and down.direction == "close"
    for text in (up.caption, up.instruction):
        assert not re.search(CLOSE_WORDS, text), text
    for text in (down.caption, down.instruction):
        assert not re.search(OPEN_WORDS, text), text
    for d, texts in ((up, (up.caption, up.instruction)), (down, (down.caption, down.instruction))):
        allowed = action_verbs("revolute", d.direction, "screen")
        for (head, particle), text in zip(d.verbs, texts, strict=True):
            assert (head, particle) in allowed
            assert _verb_in(text, head, particle), (head, particle, text)


def test_drawer_pulls_out_and_pushes_in():
    outs = {describe(drawer(0.0, 0.2), s).verbs[0] for s in range(60)}
    ins = {describe(drawer(0.3, 0.1), s).verbs[0] for s in range(60)}
    assert ("pull", "out") in outs and ("push", "in") in ins
    assert not outs & ins
    assert all(h not in ("push", "close") for h, _ in outs)
    assert all(h not in ("pull", "draw", "open") for h, _ in ins)


def test_temples_unfold_and_fold():
    kw = dict(category="eyeglasses", part_noun="left temple", joint_type="revolute",
              joint_range=(0.0, 1.6), region_label="tip", grasp_point=(0.0, -0.07, 0.02),
              part_bounds=((-0.13, -0.075, 0.01), (0.0, -0.065, 0.03)),
              hand_rot=(0.0, 0.0, 0.0))  # fmt: skip
    opens = [describe(MotionFacts(start=0.0, end=1.4, **kw), s) for s in range(30)]
    closes = [describe(MotionFacts(start=1.4, end=0.0, **kw), s) for s in range(30)]
    assert any(re.search(r"\bunfold", d.caption) for d in opens)
    assert any(re.search(r"\bfold", d.caption) for d in closes)
    assert not any(re.search(r"\bunfold", d.caption + d.instruction) for d in closes)
    assert all("left temple" in d.caption for d in opens + closes)


def test_dishwasher_door_going_down_is_pulled_down_not_lifted():
    kw = dict(category="dishwasher", part_noun="door", joint_type="revolute",
              joint_range=(0.0, 1.57), region_label="handle", grasp_point=(0.33, 0.0, 0.8),
              part_bounds=((0.3, -0.3, 0.05), (0.33, 0.3, 0.85)),
              hand_rot=(0.0, 0.0, 0.0))  # fmt: skip
    verbs_down = {describe(MotionFacts(start=0.0, end=1.5, motion=(0.5, 0, -0.7), **kw), s).verbs[0]
                  for s in range(80)}  # fmt: skip
    verbs_up = {describe(MotionFacts(start=1.5, end=0.0, motion=(-0.5, 0, 0.7), **kw), s).verbs[0]
                for s in range(80)}  # fmt: skip
    assert ("lower", "") in verbs_down or ("pull", "down") in verbs_down
    assert not {("lift", ""), ("raise", ""), ("lift", "up")} & verbs_down
    assert {("lift", ""), ("raise", ""), ("lift", "up")} & verbs_up
    assert not {("lower", ""), ("pull", "down"), ("push", "down")} & verbs_up


def _expected_level(fraction: float) -> str:
    # The documented thresholds, restated independently of the implementation.
    for bound, name in ((0.2, "slightly"), (0.4, "partway"), (0.6, "halfway"), (0.85, "most")):
        if fraction < bound:
            return name
    return "full"


@pytest.mark.parametrize("fraction", [0.05, 0.15, 0.25, 0.38, 0.45, 0.55, 0.65, 0.8, 0.9, 0.95])
def test_amount_word_agrees_with_the_fraction_of_the_range(fraction):
    level = _expected_level(fraction)
    assert amount_level(fraction) == level
    phrases = {name: p for _, name, p in AMOUNT_LEVELS}
    for seed in range(12):
        d = describe(screen(0.0, fraction * RANGE[1]), seed)
        assert d.amount_level == level
        for text in (d.caption, d.instruction):
            assert any(p in text for p in phrases[level]), text
            others = [p for n, ps in phrases.items() if n != level for p in ps]
            assert not any(re.search(rf"\b{re.escape(p)}\b", text) for p in others), text


def test_closing_to_the_limit_says_so():
    for seed in range(10):
        d = describe(screen(1.0, 0.0), seed)
        assert d.amount_level == "limit"
        assert re.search(r"fully closed|closes completely|until it stops", d.caption), d.caption


def test_the_number_is_the_size_of_the_change():
    delta = math.radians(73.0)
    for seed in range(10):
        c = caption(screen(0.2, 0.2 + delta), seed)
        assert "73 degrees" in c
        i = instruction(screen(0.2 + delta, 0.2), seed)
        assert "73 degrees" in i
    assert "18 centimetres" in caption(drawer(0.0, 0.18), 0)
    assert format_amount("prismatic", -0.025) == "2.5 centimetres"
    assert format_amount("revolute", math.radians(1.0)) == "1.0 degrees"


@pytest.mark.parametrize(
    "y, side", [(0.15, "left"), (0.06, "left"), (0.0, "centre"), (-0.05, "centre"),
                (-0.07, "right"), (-0.15, "right")],
)  # fmt: skip
def test_location_word_agrees_with_the_grasp_point(y, side):
    # The object's own left is +y (its front faces +x), as in its region names.
    lo, hi = SCREEN_BOUNDS[0][1], SCREEN_BOUNDS[1][1]
    u = (y - lo) / (hi - lo)
    independent = "left" if u > 2 / 3 else ("right" if u < 1 / 3 else "centre")
    assert independent == side
    assert location_of((0.12, y, 0.03), SCREEN_BOUNDS) == side
    for seed in range(12):
        d = describe(screen(y=y), seed)
        assert d.location == side
        for text in (d.caption, d.instruction):
            assert any(p in text for p in LOCATION_PHRASES[side]), text
            others = [p for s, ps in LOCATION_PHRASES.items() if s != side for p in ps]
            assert not any(p in text for p in others), text


def test_narrow_parts_are_held_in_the_middle():
    assert location_of((0, 0.004, 0), ((0, -0.005, 0), (0.1, 0.005, 0.01))) == "centre"


@pytest.mark.parametrize(
    "rotvec, palm, fingers",
    [
        ((0.0, 0.0, 0.0), "down", "front"),  # hand frame = object frame: palm -z, fingers +x
        ((math.pi, 0.0, 0.0), "up", "front"),
        ((0.0, math.pi / 2, 0.0), "back", "down"),  # dorsal z -> +x: the palm faces -x, inward
        ((0.0, 0.0, math.pi), "down", "back"),
        ((0.0, 0.0, math.pi / 2), "down", "left"),  # fingers +y: the object's left
    ],
)
def test_wrist_orientation_words(rotvec, palm, fingers):
    assert wrist_orientation(rotvec) == (palm, fingers)
    for seed in range(10):
        d = describe(screen(rot=rotvec), seed)
        assert d.palm == palm
        assert any(p in d.caption.lower() for p in PALM_SHORT[palm] + PALM_WITH[palm]), d.caption


def test_part_noun_and_region_label_appear():
    for seed in range(30):
        d = describe(drawer(0.0, 0.3), seed)
        for text in (d.caption, d.instruction):
            assert "drawer" in text and "handle" in text


def test_many_distinct_phrasings_and_determinism():
    f = screen(0.0, 1.1, y=-0.1)
    caps = [caption(f, s) for s in range(200)]
    inss = [instruction(f, s) for s in range(200)]
    assert len(set(caps)) >= 50 and len(set(inss)) >= 50
    assert caps[17] == caption(f, 17) and inss[3] == instruction(f, 3)
    assert set(caps).isdisjoint(inss)


def test_instructions_address_an_executor():
    starts = ("Could you ", "Please ", "Grab the ", "Take hold of ", "I need ")
    for seed in range(50):
        text = instruction(drawer(0.0, 0.1), seed)
        assert text.startswith(starts), text
        assert text[-1] in ".?"
    assert any(instruction(drawer(), s).startswith("Could you") for s in range(50))


def test_sentences_are_clean():
    for seed in range(100):
        for text in (caption(screen(0.3, 2.0), seed), instruction(drawer(0.3, 0.0), seed)):
            assert "{" not in text and "  " not in text and " ," not in text
            assert text[0].isupper()


def test_bad_inputs():
    with pytest.raises(InvalidChoiceError, match="joint type"):
        screen(joint_type="ball")
    with pytest.raises(InvalidArgumentError, match="grasp_point"):
        screen(grasp_point=(0.0, 0.0))
    with pytest.raises(InvalidArgumentError, match="joint_range"):
        screen(joint_range=(1.0, 1.0))
    with pytest.raises(InvalidArgumentError, match="front"):
        location_of((0, 0, 0), SCREEN_BOUNDS, front=(0, 0, 1))
    assert np.isclose(screen(0.0, 5.0).fraction, 1.0)


def test_every_verb_of_the_tables_is_spelled_right():
    from haoi_envs.data import captions as c

    expected = {
        "bring": ("brings", "brought"), "close": ("closes", "closed"), "draw": ("draws", "drawn"),
        "flip": ("flips", "flipped"), "fold": ("folds", "folded"), "lift": ("lifts", "lifted"),
        "lower": ("lowers", "lowered"), "open": ("opens", "opened"),
        "press": ("presses", "pressed"), "pull": ("pulls", "pulled"),
        "push": ("pushes", "pushed"), "raise": ("raises", "raised"), "roll": ("rolls", "rolled"),
        "shut": ("shuts", "shut"), "slide": ("slides", "slid"), "spread": ("spreads", "spread"),
        "squeeze": ("squeezes", "squeezed"), "swing": ("swings", "swung"),
        "tilt": ("tilts", "tilted"), "unfold": ("unfolds", "unfolded"),
    }  # fmt: skip
    heads = {h for table in (c._GENERIC_VERBS, c._NOUN_VERBS, c._MOTION_VERBS)
             for verbs in table.values() for h, _ in verbs}  # fmt: skip
    assert heads == set(expected)
    assert {h: conjugate(h) for h in heads} == expected
    assert conjugate("grip") == ("grips", "gripped") and conjugate("tow") == ("tows", "towed")
    texts = [caption(screen(0.0, 1.2), seed=s) for s in range(200)]
    flipped = [t for t in texts if "flip" in t]
    assert flipped and not any("fliped" in t for t in flipped)
