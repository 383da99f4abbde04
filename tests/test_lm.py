"""The manipulation language model: vocabulary, prompts, text facts, model, decoding, L_temp."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from policies.lm.config import LMConfig
from policies.lm.errors import LMInputError
from policies.lm.generate import SamplingConfig, generate
from policies.lm.instruction import facts_vector, parse_instruction
from policies.lm.model import Conditioning, ManipulationLM, sample_next
from policies.lm.prompts import (
    NO_FRAME,
    build_prompt,
    eval_split,
    random_prompt,
    teacher_forced,
)
from policies.lm.sequences import keyframe_count, keyframe_indices, upsample
from policies.lm.temporal_loss import soft_latents, temporal_loss
from policies.lm.vocab import EG_ID, GAP_ID, HO_ID, IGNORE, SG_ID, Vocabulary


def tiny_lm_config(**kw) -> LMConfig:
    args = dict(
        token_names=("g", "l", "r1", "j"),
        codebook_size=8,
        d_model=32,
        num_layers=2,
        num_heads=2,
        dropout=0.0,
        max_text_tokens=12,
        text_dim=16,
        object_points=16,
        object_tokens=2,
        frame_stride=1,
        max_frames=8,
        min_frames=2,
        corrupt_prob=0.0,
        lambda_temp=0.0,
    )
    args.update(kw)
    return LMConfig(**args)


def random_cond(cfg: LMConfig, B: int, seed: int = 0) -> Conditioning:
    g = torch.Generator().manual_seed(seed)
    L = cfg.max_text_tokens
    mask = torch.ones(B, L, dtype=torch.bool)
    mask[:, L // 2 :] = False
    return Conditioning(
        torch.randn(B, cfg.object_points, 5, generator=g),
        torch.randn(B, 17, generator=g),
        torch.randn(B, 15, generator=g),
        torch.randn(B, L, cfg.text_dim, generator=g),
        mask,
    )


# ---------------------------------------------------------------------------- vocabulary
def test_vocabulary_round_trip_and_ranges():
    v = Vocabulary(("g", "l", "r1", "j"), 8)
    assert v.size == 5 + 32
    t = torch.tensor([[0, 1, 2, 3], [7, 6, 5, 4]])
    ids = v.frames_to_ids(t)
    assert ids.tolist() == [5, 14, 23, 32, 12, 19, 26, 33]
    assert torch.equal(v.ids_to_frames(ids), t)
    with pytest.raises(LMInputError, match=r"\[0, 8\)"):
        v.frames_to_ids(torch.tensor([[0, 1, 2, 8]]))
    with pytest.raises(LMInputError, match="whole frames"):
        v.ids_to_frames(ids[:-1])
    with pytest.raises(LMInputError, match="outside"):
        v.ids_to_frames(torch.tensor([5, 5, 23, 32]))  # an l position holding a g id


def test_grammar_rows():
    v = Vocabulary(("g", "l", "r1", "j"), 8)
    m = v.column_mask()
    assert m[0].sum() == 8 and m[0, 5:13].all() and not m[0, HO_ID]
    assert m[4, HO_ID] and m[4, 5:13].all() and m[4].sum() == 9
    assert m[5].sum() == 1 and m[5, HO_ID]
    # min 2 frames, max 3: <HO> not before 2 frames, forced after 3.
    assert [v.allowed(p, 2, 3) for p in range(13)] == [0, 1, 2, 3, 0, 1, 2, 3, 4, 1, 2, 3, 5]


# ---------------------------------------------------------------------------- instructions
@pytest.mark.parametrize(
    ("text", "amount", "form", "direction", "category"),
    [
        ("Open the laptop's screen to 86 degrees.", math.radians(86), "target", "open", "laptop"),
        ("Close the box's lid fully.", None, "limit", "close", "box"),
        ("Could you lift the screen halfway, 45 degrees?", math.radians(45), "delta", "open", None),
        ("Please pull the drawer out a short way, 12 centimetres.", 0.12, "delta", None, "cabinet"),
        (
            "Fold the glasses' left temple by 30 deg",
            math.radians(30),
            "delta",
            "close",
            "eyeglasses",
        ),
        ("Slide it 15 mm", 0.015, "delta", None, None),
    ],
)
def test_parse_instruction(text, amount, form, direction, category):
    f = parse_instruction(text)
    assert f.form == form and f.direction == direction and f.category == category
    if amount is None:
        assert f.amount is None
    else:
        assert f.amount == pytest.approx(amount)


@pytest.mark.parametrize(
    ("text", "side"),
    [
        ("Grab the screen by the front edge near the left end and raise it by 27 degrees.", "left"),
        ("Hold the lid on the right-hand side, palm facing left, and open it.", "right"),
        ("Take the handle in the middle with the fingers pointing left.", "centre"),
        ("Fold the left temple.", None),  # a part's name, not where to hold it
        ("Open the laptop's screen to 90 degrees.", None),
    ],
)
def test_the_side_named_is_where_to_hold_not_which_way_the_palm_faces(text, side):
    assert parse_instruction(text).side == side


def test_facts_keep_amounts_and_directions_apart():
    # The pooled sentence embedding puts "by 28" and "by 30" degrees at cosine 0.984; the facts
    # vector must tell them (and the two directions of a target) apart.
    a = facts_vector(parse_instruction("Open the screen by 28 degrees."), 0.2, 0.0, 2.0, True)
    b = facts_vector(parse_instruction("Open the screen by 30 degrees."), 0.2, 0.0, 2.0, True)
    assert np.abs(a - b).max() > 0.03
    assert a[3] == pytest.approx(math.radians(28), abs=1e-6)
    up = facts_vector(parse_instruction("Open it to 90 degrees."), 0.5, 0.0, 2.0, True)
    down = facts_vector(parse_instruction("Close it to 10 degrees."), 0.5, 0.0, 2.0, True)
    assert up[2] > 0 > down[2]  # the signed change from the start
    assert up[2] == pytest.approx(math.radians(90) - 0.5, abs=1e-6)
    left = facts_vector(parse_instruction("Hold it on the left and open it."), 0, 0, 1, True)
    right = facts_vector(parse_instruction("Hold it on the right and open it."), 0, 0, 1, True)
    assert left[-3:].tolist() == [1, 0, 0] and right[-3:].tolist() == [0, 1, 0]
    # Prismatic amounts in units of 10 cm.
    p = facts_vector(parse_instruction("Pull it out by 12 cm"), 0.0, 0.0, 0.3, False)
    assert p[3] == pytest.approx(1.2, abs=1e-6)


# ---------------------------------------------------------------------------- sequence rule
def test_keyframes_cover_the_sequence_and_thin_long_ones():
    kf = keyframe_indices(100, 8, 32)
    assert kf[0] == 0 and kf[-1] == 99 and len(kf) == 14 == keyframe_count(100, 8, 32)
    assert np.all(np.diff(kf) > 0)
    long = keyframe_indices(1000, 8, 32)
    assert len(long) == 32 and long[-1] == 999  # thinned to the bound, not cut
    with pytest.raises(LMInputError, match="at least 2 frames"):
        keyframe_count(1, 8, 32)


def test_upsample_keeps_keyframes():
    rng = np.random.default_rng(0)
    K, s = 5, 4
    rot = rng.normal(0, 0.5, (K, 3))
    pose = rng.normal(0, 0.3, (K, 45))
    trans = rng.normal(0, 0.1, (K, 3))
    r, p, t, ex = upsample(rot, pose, trans, {"q": np.arange(K, dtype=float)[:, None]}, s)
    assert r.shape == (17, 3) and p.shape == (17, 45) and ex["q"].shape == (17, 1)
    from scipy.spatial.transform import Rotation

    for k in range(K):
        d = Rotation.from_rotvec(r[k * s]) * Rotation.from_rotvec(rot[k]).inv()
        assert d.magnitude() < 1e-5
        np.testing.assert_allclose(t[k * s], trans[k], atol=1e-6)
    np.testing.assert_allclose(ex["q"][:, 0], np.arange(17) / s, atol=1e-6)


# ---------------------------------------------------------------------------- prompts
def test_prompts_of_the_three_tasks():
    v = Vocabulary(("g", "l", "r1", "j"), 8)
    tokens = torch.arange(40).reshape(10, 4) % 8
    gen = build_prompt("generation", tokens, v)
    assert gen.ids.tolist() == [SG_ID, int(v.frames_to_ids(tokens[:1])[3]), EG_ID]
    assert gen.output_frames is None
    pred = build_prompt("prediction", tokens, v, known=2)
    assert pred.ids[0] == SG_ID and pred.ids[-1] == EG_ID and len(pred.ids) == 2 + 8
    assert pred.output_frames.tolist() == list(range(2, 10))
    inter = build_prompt("interpolation", tokens, v, gap=(3, 7))
    ids = inter.ids.tolist()
    assert ids.count(GAP_ID) == 1 and len(ids) == 2 + 1 + 4 * (3 + 3)
    assert inter.frames[ids.index(GAP_ID)] == NO_FRAME
    assert inter.frames[ids.index(GAP_ID) + 1] == 7  # the suffix starts after the gap
    assert inter.output_frames.tolist() == [3, 4, 5, 6]
    with pytest.raises(LMInputError, match="prediction"):
        build_prompt("prediction", tokens, v, known=10)
    with pytest.raises(LMInputError, match="interpolation"):
        build_prompt("interpolation", tokens, v, gap=(0, 4))
    with pytest.raises(Exception, match="Did you mean 'prediction'"):
        build_prompt("predict", tokens, v)


def test_eval_splits_follow_the_paper():
    cfg = tiny_lm_config(max_frames=32)
    known, (a, b) = eval_split("prediction", 20, cfg)
    assert known == 4  # 20% known, 80% predicted
    assert 0.4 <= (b - a) / 20 <= 0.5 and a >= 1 and b < 20


def test_teacher_forced_targets_and_grammar_rows():
    cfg = tiny_lm_config()
    v = Vocabulary(cfg.token_names, cfg.codebook_size)
    tokens = torch.randint(0, 8, (5, 4), generator=torch.Generator().manual_seed(0))
    p = build_prompt("prediction", tokens, v, known=2)
    ex = teacher_forced(p, tokens, v, cfg)
    P = len(p.ids)
    assert (ex.targets[:P] == IGNORE).all()
    assert ex.ids[P] == HO_ID and ex.targets[-1] == HO_ID
    out = ex.targets[P:-1]
    assert torch.equal(v.ids_to_frames(out), tokens[2:])
    assert ex.rows[P:].tolist() == [0, 1, 2, 3] * 2 + [0, 1, 2, 3, 5]  # fixed length: <HO> forced
    assert ex.frames[P + 1 : P + 5].tolist() == [2, 2, 2, 2]
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    pa = random_prompt(tokens, v, cfg, rng_a)
    pb = random_prompt(tokens, v, cfg, rng_b)
    assert pa.task == pb.task and torch.equal(pa.ids, pb.ids)


def test_corruption_replaces_inputs_within_their_column():
    cfg = tiny_lm_config(corrupt_prob=1.0)
    v = Vocabulary(cfg.token_names, cfg.codebook_size)
    tokens = torch.zeros(6, 4, dtype=torch.long)
    p = build_prompt("generation", tokens, v)
    ex = teacher_forced(p, tokens, v, cfg, np.random.default_rng(0))
    P = len(p.ids)
    inputs = ex.ids[P + 1 :]
    cols = (inputs - 5) // 8
    assert cols.tolist() == [0, 1, 2, 3] * 6
    assert torch.equal(v.ids_to_frames(ex.targets[P:-1]), tokens)  # targets stay clean


# ---------------------------------------------------------------------------- model
def _example_batch(cfg, B=3, seed=0):
    v = Vocabulary(cfg.token_names, cfg.codebook_size)
    g = torch.Generator().manual_seed(seed)
    tokens = torch.randint(0, cfg.codebook_size, (5, 4), generator=g)
    p = build_prompt("generation", tokens, v)
    ex = teacher_forced(p, tokens, v, cfg)
    st = lambda x: torch.stack([x] * B)  # noqa: E731
    return random_cond(cfg, B, seed), st(ex.ids), st(ex.frames), st(ex.targets), st(ex.rows), p


def test_forward_masks_logits_to_the_grammar_and_learns():
    cfg = tiny_lm_config()
    torch.manual_seed(0)
    m = ManipulationLM(cfg)
    cond, ids, frames, targets, rows, _ = _example_batch(cfg)
    out, loss = m(cond, ids, frames, targets, rows)
    assert out.logits.shape == (int((targets != IGNORE).sum()), m.vocab.size)
    allowed = m.grammar[out.rows]
    assert torch.isinf(out.logits[~allowed]).all() and torch.isfinite(out.logits[allowed]).all()
    assert loss.total.item() == pytest.approx(math.log(8), rel=0.05)  # uniform at init
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    first = loss.total.item()
    for _ in range(30):
        _, loss = m(cond, ids, frames, targets, rows)
        opt.zero_grad()
        loss.total.backward()
        opt.step()
    assert loss.total.item() < 0.3 * first


def test_grasp_weight_scales_the_first_generated_keyframe_only():
    cfg = replace(tiny_lm_config(), grasp_weight=5.0)
    v = Vocabulary(cfg.token_names, cfg.codebook_size)
    tokens = torch.randint(0, cfg.codebook_size, (5, 4), generator=torch.Generator().manual_seed(1))
    gen = teacher_forced(build_prompt("generation", tokens, v), tokens, v, cfg)
    P, C = gen.output_start, v.columns
    assert torch.equal(gen.weights[:P], torch.zeros(P))  # no loss inside the prompt
    assert torch.equal(gen.weights[P : P + C], torch.full((C,), 5.0))  # the grasp keyframe
    assert torch.equal(gen.weights[P + C :], torch.ones(len(gen.weights) - P - C))
    pred = teacher_forced(build_prompt("prediction", tokens, v, known=1), tokens, v, cfg)
    assert torch.equal(pred.weights, (pred.targets != IGNORE).float())  # its hand is known
    # The model's total is the weighted sum over the same count; the logged NLL stays plain.
    torch.manual_seed(0)
    m = ManipulationLM(cfg)
    cond, ids, frames, targets, rows, _ = _example_batch(cfg)
    w = torch.stack([gen.weights] * len(ids))
    out, plain = m(cond, ids, frames, targets, rows)
    _, weighted = m(cond, ids, frames, targets, rows, weights=w)
    ce = torch.nn.functional.cross_entropy(out.logits, out.targets, reduction="none")
    n = len(ce)
    assert weighted.terms["nll"].item() == pytest.approx(plain.total.item(), rel=1e-6)
    expect = (ce * w[targets != IGNORE]).sum() / n
    assert weighted.total.item() == pytest.approx(expect.item(), rel=1e-6)
    assert weighted.total.item() > plain.total.item()
    with pytest.raises(LMInputError, match="grasp_weight"):
        replace(cfg, grasp_weight=-1.0)


def test_padding_does_not_change_real_positions():
    cfg = tiny_lm_config()
    torch.manual_seed(0)
    m = ManipulationLM(cfg).eval()
    cond, ids, frames, targets, rows, _ = _example_batch(cfg, B=1)
    pad = lambda x, v: torch.cat([x, torch.full((1, 3), v, dtype=x.dtype)], 1)  # noqa: E731
    a, _ = m(cond, ids, frames, targets, rows)
    b, _ = m(cond, pad(ids, 0), pad(frames, -1), pad(targets, IGNORE), pad(rows, 0))
    torch.testing.assert_close(a.logits, b.logits)


def test_generation_respects_the_grammar_and_the_seed_and_the_cache():
    cfg = tiny_lm_config(min_frames=2, max_frames=5)
    torch.manual_seed(1)
    m = ManipulationLM(cfg)
    cond, *_, p = _example_batch(cfg, B=4)
    outs = generate(m, cond, [p] * 4, SamplingConfig(), seed=7)
    again = generate(m, cond, [p] * 4, SamplingConfig(), seed=7)
    slow = generate(m, cond, [p] * 4, SamplingConfig(use_cache=False), seed=7)
    for a, b, c in zip(outs, again, slow, strict=True):
        assert a.shape[1] == 4 and 2 <= a.shape[0] <= 5
        assert ((a >= 0) & (a < 8)).all()
        assert torch.equal(a, b) and torch.equal(a, c)
    greedy = generate(m, cond, [p] * 4, SamplingConfig(temperature=0), seed=0)
    greedy2 = generate(m, cond, [p] * 4, SamplingConfig(temperature=0), seed=99)
    assert all(torch.equal(x, y) for x, y in zip(greedy, greedy2, strict=True))
    pred = build_prompt("prediction", torch.zeros(6, 4, dtype=torch.long), m.vocab, known=2)
    fixed = generate(m, cond.take(torch.tensor([0])), [pred])
    assert fixed[0].shape == (4, 4)  # prediction fills exactly the unknown frames
    with pytest.raises(LMInputError, match="group them"):
        generate(m, cond.take(torch.tensor([0, 1])), [p, pred])


def test_sample_next_top_k_top_p():
    logits = torch.tensor([[0.0, 1.0, 2.0, 3.0]])
    allowed = torch.tensor([[True, True, True, False]])
    g = torch.Generator().manual_seed(0)
    draws = {int(sample_next(logits, allowed, 1.0, 1, 1.0, g)) for _ in range(20)}
    assert draws == {2}  # top-1 of the allowed ids
    draws = {int(sample_next(logits, allowed, 1.0, 0, 0.5, g)) for _ in range(50)}
    assert draws == {2}  # id 2 alone holds 0.67 of the allowed mass
    draws = {int(sample_next(logits, allowed, 1.0, 0, 1.0, g)) for _ in range(200)}
    assert draws == {0, 1, 2}
    with pytest.raises(LMInputError, match="top_p"):
        SamplingConfig(top_p=0.0)


# ---------------------------------------------------------------------------- L_temp
def _rot6(R: torch.Tensor) -> torch.Tensor:
    return torch.cat([R[..., :, 0], R[..., :, 1]], -1)


def test_temporal_loss_is_zero_when_the_hand_turns_with_the_joint():
    from haoi_envs.geometry.rotations import axis_angle_to_matrix

    axis = torch.tensor([0.0, 1.0, 0.0])
    angles = torch.linspace(0.0, 1.0, 6)
    J = angles[:, None] * axis  # (6, 3)
    R0 = axis_angle_to_matrix(torch.tensor([0.3, -0.2, 0.5]))
    R = axis_angle_to_matrix(J) @ R0  # the hand turns with the part
    valid = torch.ones(1, 6, dtype=torch.bool)
    rev = torch.tensor([True])
    zero = temporal_loss(_rot6(R)[None], torch.zeros(1, 6, 3), J[None], valid, rev)
    assert zero.item() < 1e-3
    still = temporal_loss(
        _rot6(R0.expand(6, 3, 3))[None], torch.zeros(1, 6, 3), J[None], valid, rev
    )
    assert still.item() == pytest.approx(0.2, abs=1e-3)  # 1 rad over 5 transitions
    # Prismatic: the hand slides with the drawer -> 0; holds still -> |dJ| in 10 cm units.
    slide = torch.linspace(0, 0.1, 6)[:, None] * torch.tensor([1.0, 0.0, 0.0])
    eye = _rot6(torch.eye(3).expand(6, 3, 3))[None]
    pr = torch.tensor([False])
    assert temporal_loss(eye, slide[None], slide[None], valid, pr).item() < 1e-6
    assert temporal_loss(eye, torch.zeros(1, 6, 3), slide[None], valid, pr).item() == pytest.approx(
        0.2, abs=1e-5
    )


def test_joint_value_loss_is_in_tolerance_units_over_real_frames():
    from policies.lm.temporal_loss import JOINT_UNIT_M, JOINT_UNIT_RAD, joint_value_loss

    real = torch.tensor([[0.1, 0.2, 0.3, 0.0], [0.01, 0.02, 0.0, 0.0]])
    valid = torch.tensor([[True, True, True, False], [True, True, False, False]])
    rev = torch.tensor([True, False])
    assert joint_value_loss(real, real, valid, rev).item() == 0.0
    # Off by 4 units past the last real frame of each row: not counted.
    off = real + torch.tensor([[0, 0, 0, 4 * JOINT_UNIT_RAD], [0, 0, 4 * JOINT_UNIT_M, 0]])
    assert joint_value_loss(off, real, valid, rev).item() == 0.0
    # Smooth L1 in units: 3 units (revolute: 15 degrees; prismatic: 3 cm) costs 2.5 a frame.
    far = real + 3 * torch.where(rev[:, None], JOINT_UNIT_RAD, JOINT_UNIT_M)
    assert joint_value_loss(far, real, valid, rev).item() == pytest.approx(2.5, rel=1e-5)
    half = real + 0.5 * torch.where(rev[:, None], JOINT_UNIT_RAD, JOINT_UNIT_M)
    assert joint_value_loss(half, real, valid, rev).item() == pytest.approx(0.125, rel=1e-4)
    assert joint_value_loss(far, real, torch.zeros_like(valid), rev).item() == 0.0


def test_soft_latents_carry_gradients_to_the_logits():
    cfg = tiny_lm_config()
    torch.manual_seed(0)
    m = ManipulationLM(cfg)
    cond, ids, frames, targets, rows, _ = _example_batch(cfg, B=2)
    out, _ = m(cond, ids, frames, targets, rows)
    books = [torch.randn(8, 3) for _ in range(4)]
    out_frames = torch.arange(5).expand(2, 5)
    z, valid = soft_latents(out, out_frames, books, m.vocab)
    assert z.shape == (2, 5, 4, 3) and valid.all()
    z.square().sum().backward()
    assert m.head.weight.grad is not None and m.head.weight.grad.abs().sum() > 0


def test_config_round_trip_and_errors():
    cfg = tiny_lm_config(task_weights=(1.0, 0.0, 2.0))
    again = LMConfig.from_json(cfg.to_json())
    assert again == cfg
    with pytest.raises(LMInputError, match="unknown keys"):
        LMConfig.from_dict({"d_modle": 3})
    with pytest.raises(LMInputError, match="lambda_joint"):
        tiny_lm_config(lambda_joint=-1.0)
    # A configuration saved before L_J existed loads with it off.
    old = json.loads(cfg.to_json())
    del old["lambda_joint"]
    assert LMConfig.from_dict(old).lambda_joint == 0.0
    with pytest.raises(LMInputError, match="num_heads"):
        replace(cfg, num_heads=3)
    with pytest.raises(Exception, match="Did you mean 'small'"):
        replace(cfg, backbone="smal")


def test_wrist_angles_stay_continuous_through_gimbal_lock():
    from haoi_envs.geometry.rotations import euler_xyz_to_matrix_np, matrix_to_euler_xyz_np
    from haoi_envs.hand.mjcf import continuous_wrist_angles

    # A rotation passing near b = -pi/2, where Euler xyz angles a and c swing by ~pi.
    b = np.linspace(-1.2, -1.9, 30)
    e = np.stack([np.full(30, 0.3), b, np.full(30, -0.5)], 1)
    raw = np.stack([matrix_to_euler_xyz_np(euler_xyz_to_matrix_np(x)) for x in e])
    fixed = continuous_wrist_angles(raw)
    assert np.abs(np.diff(raw, axis=0)).max() > 1.0  # the frame-by-frame conversion jumps
    assert np.abs(np.diff(fixed, axis=0)).max() < 0.1
    for x, y in zip(fixed, e, strict=True):  # the same rotations
        np.testing.assert_allclose(euler_xyz_to_matrix_np(x), euler_xyz_to_matrix_np(y), atol=1e-9)


def test_tracking_targets_respect_the_wrist_step():
    from policies.lm.tracking import _within_step_limits

    t = np.zeros((3, 8))
    t[1, 0] = 0.05  # 5 steps of 1 cm
    t[2, 0] = 0.05
    t[2, 7] = 1.0
    out = _within_step_limits(t, np.array([0.01] * 3 + [0.05] * 3))
    assert len(out) == 1 + 5 + 1
    assert np.abs(np.diff(out[:, :6], axis=0)).max() <= 0.01 + 1e-12
    np.testing.assert_allclose(out[-1], t[-1])


# ---------------------------------------------------------------------------- evaluation
def test_displacement_errors_and_baselines_by_hand():
    from policies.lm.evaluation import (
        aligned,
        displacement_errors,
        hold_last,
        linear_gap,
        wilson_interval,
    )

    real = np.zeros((5, 21, 3))
    real[:, :, 0] = np.arange(5)[:, None] * 0.01  # moves 1 cm a frame along x
    pred = real.copy()
    pred[:, 0, 1] += 0.002  # the wrist 2 mm off in y, everywhere
    e = displacement_errors(pred, real)
    assert e.wrist_ade == pytest.approx(2.0) and e.wrist_fde == pytest.approx(2.0)
    assert e.ade == pytest.approx(2.0 / 21) and e.fde == pytest.approx(2.0 / 21)
    held = hold_last(real, 1, np.arange(2, 5))
    assert displacement_errors(held, real[2:]).ade == pytest.approx(20.0)  # 1, 2, 3 cm
    np.testing.assert_allclose(linear_gap(real, 1, 4), real[1:4])  # a straight line is exact
    shifted = real + np.array([0.05, 0.0, 0.0])
    moved = aligned(shifted, real, [1], np.arange(2, 5))
    np.testing.assert_allclose(moved, real[2:], atol=1e-12)
    lo, hi = wilson_interval(5, 10)
    assert lo < 0.5 < hi and lo == pytest.approx(1 - hi)
    assert wilson_interval(0, 10)[0] == 0.0
