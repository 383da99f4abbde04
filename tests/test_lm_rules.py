"""Decoding rules: what a stated change can mean, the <j> rule that keeps to it, and a
completion's <g> kept among its context's."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_lm import _example_batch, tiny_lm_config

from policies.lm.amount_constraint import JointAmount
from policies.lm.constraint import ColumnMask, FirstIdMask, apply_constraints, known_grasp
from policies.lm.generate import SamplingConfig, generate
from policies.lm.instruction import parse_instruction, tolerance
from policies.lm.model import ManipulationLM
from policies.lm.vocab import HO_ID, Vocabulary

D40 = math.radians(40)


@pytest.mark.parametrize(
    ("text", "start", "expect"),
    [
        ("Push it by 40 degrees.", 0.1, (0.1 + D40,)),  # closing would pass the closed limit
        ("Push it by 40 degrees.", 1.9, (1.9 - D40,)),  # opening would pass the open limit
        ("Push it by 40 degrees.", 1.0, (1.0 + D40, 1.0 - D40)),  # either way fits: both
        ("Lift the screen by 40 degrees.", 1.9, (1.9 - D40,)),  # "lift" past upright closes
        ("Open it by 40 degrees.", 1.0, (1.0 + D40,)),  # both fit: the verb decides
        ("Close it by 40 degrees.", 1.0, (1.0 - D40,)),
        ("Open it to 86 degrees.", 0.3, (math.radians(86),)),
        ("Open it to 150 degrees.", 0.3, (2.0,)),  # a target past the range is its limit
        ("Close it fully.", 1.0, (0.0,)),
        ("Move it until it stops.", 1.0, (2.0, 0.0)),
        ("Open it.", 1.0, ()),
    ],
)
def test_targets_of_an_instruction_keep_to_the_range(text, start, expect):
    f = parse_instruction(text)
    got = f.targets(start, 0.0, 2.0)
    assert got == pytest.approx(expect)
    d = f.delta(start, 0.0, 2.0)
    assert (d is None) if len(expect) != 1 else d == pytest.approx(expect[0] - start)


@pytest.mark.parametrize(
    ("text", "start", "expect"),
    [
        ("Open it to 86 degrees.", 0.3, 1.0),
        ("Close it to 10 degrees.", 1.0, -1.0),
        ("Close it fully.", 1.0, -1.0),
        ("Push it by 40 degrees.", 0.1, 1.0),  # only opening fits the range
        ("Push it by 40 degrees.", 1.0, None),  # either way fits and the verb says neither
        ("Open it.", 1.0, 1.0),  # no amount: the verb
        ("Move it.", 1.0, None),
        ("Open it to 86 degrees.", math.radians(86), 1.0),  # already there: the verb
    ],
)
def test_the_way_an_instruction_moves_the_joint(text, start, expect):
    assert parse_instruction(text).motion_sign(start, 0.0, 2.0) == expect


def test_a_change_that_fits_within_the_tolerance_still_fits():
    # 5 degrees past the limit is within the success tolerance: both ways stay possible.
    start = D40 - math.radians(4)
    assert len(parse_instruction("Push it by 40 degrees.").targets(start, 0.0, 2.0)) == 2
    assert tolerance("prismatic") == 0.01 and tolerance("revolute") == pytest.approx(0.0873, 1e-3)


VOCAB = Vocabulary(("g", "l", "r1", "j"), 8)
VALUES = np.linspace(0.0, 1.4, 8)  # rad of each <j> entry: 0, 0.2, ..., 1.4
TOL = math.radians(5)


def _ids(entries) -> torch.Tensor:
    return torch.as_tensor([VOCAB.offset(3) + e for e in entries])


def _frames(js) -> torch.Tensor:
    """(1, 4 * len(js)) ids of frames whose <j> entries are ``js`` (other columns 0)."""
    return VOCAB.frames_to_ids(torch.as_tensor([[0, 0, 0, e] for e in js]))[None]


def _allowed(position: int, B: int = 1) -> torch.Tensor:
    row = VOCAB.column_mask()[VOCAB.allowed(position, 1, 5)]
    return row.expand(B, -1)


def test_the_joint_rule_keeps_the_band_and_closes_only_at_the_target():
    rule = JointAmount(VALUES, VOCAB, 0.0, (0.8,), TOL, max_frames=5)
    flat = torch.zeros(1, VOCAB.size)
    none = torch.zeros(1, 0, dtype=torch.long)
    assert rule.restrict(0, none, _allowed(0), flat) is None  # a <g>: free
    band = rule.restrict(3, _frames([0])[:, :3], _allowed(3), flat)
    assert torch.equal(torch.nonzero(band[0]).squeeze(1), _ids(range(5)))  # 0 ... 0.8 rad
    # After a frame at 0.4 rad the output may not close; after one at 0.8 it may.
    short = rule.restrict(4, _frames([2]), _allowed(4), flat)
    there = rule.restrict(4, _frames([4]), _allowed(4), flat)
    assert not short[0, HO_ID] and there[0, HO_ID]
    assert short[0, VOCAB.offset(0) : VOCAB.offset(0) + 8].all()  # a new frame may start
    # The last frame the length bound allows must reach the target.
    last = rule.restrict(19, _frames([1, 2, 3, 3, 0])[:, :19], _allowed(19), flat)
    assert torch.equal(torch.nonzero(last[0]).squeeze(1), _ids([4]))


def test_where_the_model_would_close_short_the_next_joint_token_reaches_the_target():
    rule = JointAmount(VALUES, VOCAB, 0.0, (0.8,), TOL, max_frames=5)
    close = torch.zeros(2, VOCAB.size)
    close[0, HO_ID] = 10.0  # row 0 would close, row 1 would go on
    out = torch.cat([_frames([2]), _frames([2])])
    rule.restrict(0, out[:, :0], _allowed(0, 2), close)
    gate = rule.restrict(4, out, _allowed(4, 2), close)
    assert not gate[:, HO_ID].any()
    nxt = torch.cat([_frames([2, 2]), _frames([2, 2])])
    j = rule.restrict(7, nxt[:, :7], _allowed(7, 2), close)
    assert torch.equal(torch.nonzero(j[0]).squeeze(1), _ids([4]))  # row 0: the target only
    assert torch.equal(torch.nonzero(j[1]).squeeze(1), _ids(range(5)))  # row 1: the band
    there = torch.cat([_frames([2, 4]), _frames([2, 4])])
    end = rule.restrict(8, there, _allowed(8, 2), -close)  # neither would close now
    assert torch.nonzero(end[0]).squeeze(1).tolist() == [HO_ID]  # row 0 closes after it
    assert end[1, HO_ID] and end[1].sum() > 1  # row 1 may close or go on


def test_either_way_an_output_keeps_to_the_side_it_has_taken():
    rule = JointAmount(VALUES, VOCAB, 0.6, (1.0, 0.2), TOL, max_frames=5)
    flat = torch.zeros(3, VOCAB.size)
    out = torch.cat([_frames([3, 0]), _frames([3, 5]), _frames([3, 1])])  # 0.6, 1.0 / 0.2
    rule.restrict(0, out[:, :0], _allowed(0, 3), flat)
    first = rule.restrict(3, out[:, :3], _allowed(3, 3), flat)
    assert torch.equal(torch.nonzero(first[0]).squeeze(1), _ids(range(1, 6)))  # 0.2 ... 1.0
    out[:, 7] = _ids([3, 5, 1])  # second frames at 0.6 (start), 1.0 (up), 0.2 (down)
    nxt = torch.cat([out, _frames([0]).expand(3, -1)], 1)
    j = rule.restrict(11, nxt[:, :11], _allowed(11, 3), flat)
    assert torch.equal(torch.nonzero(j[0]).squeeze(1), _ids(range(1, 6)))  # still both
    assert torch.equal(torch.nonzero(j[1]).squeeze(1), _ids(range(3, 6)))  # 0.6 ... 1.0
    assert torch.equal(torch.nonzero(j[2]).squeeze(1), _ids(range(1, 4)))  # 0.2 ... 0.6
    gate = rule.restrict(8, out, _allowed(8, 3), flat)
    assert gate[:, HO_ID].tolist() == [False, True, True]  # either target lets it close
    assert rule.reachable
    assert not JointAmount(VALUES, VOCAB, 0.0, (0.9, 1.9), TOL, 5).reachable  # 1.9: no entry
    with pytest.raises(ValueError, match="target"):
        JointAmount(VALUES, VOCAB, 0.0, (), TOL, 5)


def test_a_rule_that_would_allow_nothing_leaves_the_row_as_it_was():
    allowed = _allowed(0, 2)
    none = FirstIdMask(torch.zeros(VOCAB.size, dtype=torch.bool))
    one = torch.zeros(2, VOCAB.size, dtype=torch.bool)
    one[0, VOCAB.offset(0) + 3] = True
    got = apply_constraints([none, FirstIdMask(one)], 0, torch.zeros(2, 0), allowed, None)
    assert torch.nonzero(got[0]).squeeze(1).tolist() == [VOCAB.offset(0) + 3]
    assert torch.equal(got[1], allowed[1])


@pytest.mark.parametrize("temperature", [0.0, 1.0])
def test_generated_joint_tokens_keep_to_the_rule(temperature):
    cfg = tiny_lm_config(min_frames=2, max_frames=5)
    torch.manual_seed(1)
    m = ManipulationLM(cfg)
    cond, *_, p = _example_batch(cfg, B=6)
    rule = JointAmount(VALUES, m.vocab, 0.0, (0.8,), TOL, max_frames=5)
    outs = generate(
        m, cond, [p] * 6, SamplingConfig(temperature=temperature), 3, constraints=[rule]
    )
    free = generate(m, cond, [p] * 6, SamplingConfig(temperature=temperature), 3)
    for o in outs:
        v = VALUES[o[:, 3].numpy()]
        assert ((v >= -TOL) & (v <= 0.8 + TOL)).all() and abs(v[-1] - 0.8) <= TOL
    ends = [abs(VALUES[int(o[-1, 3])] - 0.8) <= TOL for o in free]
    assert not all(ends)  # the untrained model alone does not end there


def test_a_completion_keeps_the_grasp_entries_of_its_known_frames():
    tokens = torch.as_tensor([[1, 0, 0, 0], [1, 0, 0, 1], [5, 0, 0, 2], [6, 0, 0, 3]])
    rule = known_grasp(VOCAB, tokens, torch.as_tensor([0, 1, 2]))
    assert isinstance(rule, ColumnMask)
    g = torch.nonzero(rule.restrict(4, torch.zeros(1, 4), _allowed(4), None)[0]).squeeze(1)
    assert g.tolist() == [VOCAB.offset(0) + 1, VOCAB.offset(0) + 5]  # not 6: frame 3 is unknown
    assert rule.restrict(5, torch.zeros(1, 5), _allowed(5), None) is None  # other columns free
    assert known_grasp(Vocabulary(("s",), 8), tokens[:, :1], torch.as_tensor([0])) is None
    cfg = tiny_lm_config(min_frames=2, max_frames=5)
    torch.manual_seed(1)
    m = ManipulationLM(cfg)
    cond, *_ = _example_batch(cfg, B=4)
    from policies.lm.prompts import build_prompt

    ctx = torch.as_tensor([[2, 1, 1, 1]] * 3 + [[7, 1, 1, 1]] * 3)
    pred = build_prompt("prediction", ctx, m.vocab, known=3)
    rule = known_grasp(m.vocab, ctx, torch.arange(3))
    outs = generate(m, cond, [pred] * 4, SamplingConfig(), seed=0, constraints=[rule])
    free = generate(m, cond, [pred] * 4, SamplingConfig(), seed=0)
    assert all((o[:, 0] == 2).all() for o in outs)
    assert not all((o[:, 0] == 2).all() for o in free)  # the untrained model alone wanders


def test_rows_of_one_batch_keep_their_own_rules():
    from policies.lm.constraint import RowConstraints

    cfg = tiny_lm_config(min_frames=2, max_frames=5)
    torch.manual_seed(1)
    m = ManipulationLM(cfg)
    cond, *_, p = _example_batch(cfg, B=6)
    low = JointAmount(VALUES, m.vocab, 0.0, (0.4,), TOL, max_frames=5)
    high = JointAmount(VALUES, m.vocab, 0.0, (1.2,), TOL, max_frames=5)
    rows = RowConstraints([(torch.as_tensor([0, 2]), low), (torch.as_tensor([1, 3]), high)])
    outs = generate(m, cond, [p] * 6, SamplingConfig(), 3, constraints=[rows])
    for k, target in ((0, 0.4), (2, 0.4), (1, 1.2), (3, 1.2)):
        v = VALUES[outs[k][:, 3].numpy()]
        assert ((v >= -TOL) & (v <= target + TOL)).all() and abs(v[-1] - target) <= TOL
    # Rows 4 and 5 follow no rule: as drawn without any, from the same seed.
    free = generate(m, cond, [p] * 6, SamplingConfig(), 3)
    for k in (4, 5):
        assert torch.equal(outs[k], free[k])


def test_the_named_region_is_read_by_its_label_the_longest_first():
    from haoi_envs.objects import make_object
    from policies.lm.region_constraint import named_region

    stapler = make_object("stapler", 0)
    door = make_object("dishwasher", 0, variant="door")
    laptop = make_object("laptop", 0)
    assert named_region("Hold it by the front end, palm toward the front.", stapler, "arm") == (
        "front end"
    )
    assert named_region("Hold it by the top near the left end.", stapler, "arm") == "top"
    assert named_region("Hold the front end, then the top.", stapler, "arm") is None  # both said
    assert named_region("Open the stapler.", stapler, "arm") is None  # none said
    assert named_region("Hold the door by its top edge.", door, "door") == "top edge"
    assert named_region("Take the handle on the left.", door, "door") == "handle"
    assert named_region("Grab the left corner of the screen.", laptop, "screen") == "corner"
    assert named_region("Grab the screen's front edge.", laptop, "screen") == "front edge"
    assert named_region("Hold the stoppers.", stapler, "arm") is None
    glasses = make_object("eyeglasses", 0)
    temple = glasses.joints[0].part
    assert {g.label for g in glasses.grasp_regions if g.part == temple} == {"middle", "tip"}
    # "near the middle" says the side (a caption's location phrase), not the region
    assert named_region("Hold its tip near the middle, palm down.", glasses, temple) == "tip"
    assert named_region("Grab the middle at the centre.", glasses, temple) == "middle"


def test_a_hand_at_a_regions_centre_is_read_at_that_region():
    from haoi_envs.constants import FINGERTIP_KEYPOINTS
    from haoi_envs.objects import make_object
    from policies.lm.region_constraint import hand_regions, part_regions

    for category, variant in (("stapler", None), ("dishwasher", "door"), ("cabinet", None)):
        obj = make_object(category, 0, variant=variant)
        j = 0
        part = obj.joints[j].part
        q = np.asarray(obj.joint_ranges)[:, 0] + 0.3 * np.ptp(obj.joint_ranges, axis=1)
        pose = obj.part_pose(part, q)
        regions = part_regions(obj, part)
        assert len({g.label for g in regions}) >= 2
        hands = np.zeros((len(regions), 21, 3))
        for k, g in enumerate(regions):  # every keypoint 20 cm off, the fingertips at the centre
            centre = pose[:3, :3] @ np.asarray(g.center) + pose[:3, 3]
            hands[k] = centre + 0.2
            hands[k, list(FINGERTIP_KEYPOINTS)] = centre
        assert hand_regions(hands, obj, j, q) == [g.label for g in regions]


def test_the_named_hand_orientation_is_read_from_every_caption_form():
    from haoi_envs.data.captions import FINGER_PHRASES, PALM_SHORT, PALM_WITH
    from policies.lm.orientation_constraint import HandOrientation, named_orientation

    for palm, phrases in PALM_WITH.items():
        for p in (*phrases, *PALM_SHORT[palm]):
            assert named_orientation(f"Open the lid {p}.") == HandOrientation(palm, None)
            you = p.replace("the palm", "your palm").replace("its palm", "your palm")
            assert named_orientation(f"Open the lid {you}.").palm == palm
        for p in PALM_SHORT[palm]:  # the captions' "your palm down" and capitalised forms
            assert named_orientation(f"Open the lid with your {p}.").palm == palm
            assert named_orientation(f"{p[0].upper() + p[1:]}, open the lid.").palm == palm
    for fingers, p in FINGER_PHRASES.items():
        got = named_orientation(f"With the palm facing up and {p}, lift it.")
        assert got == HandOrientation("up", fingers)
        assert (
            named_orientation(f"Lift it with {p.replace('the fingers', 'your fingers')}.").fingers
            == fingers
        )
    # Not said, or said two ways: no rule. The side words are not read as a direction.
    assert not named_orientation("Open the laptop's screen on the left by 30 degrees.").named
    two = named_orientation("Palm up, then palm down, open it.")
    assert two.palm is None and not two.named


def test_hand_orientations_read_the_palm_and_fingers_as_the_captions_do():
    from scipy.spatial.transform import Rotation

    from haoi_envs.data.captions import wrist_orientation
    from policies.lm.orientation_constraint import (
        HandOrientation,
        hand_orientations,
        orientation_held,
    )

    rots = Rotation.random(40, random_state=0).as_rotvec()
    got = hand_orientations(rots)
    assert got == [wrist_orientation(r) for r in rots]
    # The identity hand: fingers along +x (front), palm normal -z (down).
    assert hand_orientations(np.zeros((1, 3))) == [("down", "front")]
    held = orientation_held(rots, HandOrientation(palm=got[0][0]))
    assert held.dtype == bool and held.shape == (40,)
    assert held.tolist() == [p == got[0][0] for p, _ in got]
    both = orientation_held(rots, HandOrientation(*got[1]))
    assert both.tolist() == [g == got[1] for g in got]
    assert orientation_held(rots, HandOrientation()).all()
