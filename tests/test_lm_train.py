"""Training and using the language model on a tiny dataset: corpus, runs, resume, checkpoints,
the token policy, the physics check, ``haoi generate``, the Hugging Face backbone."""

from __future__ import annotations

import argparse
import json
import os
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from haoi_envs.data import HaoiLangDataset
from policies.lm.checkpoint import load_lm_checkpoint, tokenizer_checksum
from policies.lm.config import LMConfig
from policies.lm.corpus import load_corpus
from policies.lm.errors import LMCheckpointError, LMInputError
from policies.lm.motion_timing import decoded_timestep
from policies.lm.physics_check import physics_check
from policies.lm.policy import TokenPolicy, load_sequence
from policies.lm.trainer import LMTrainConfig, train_lm
from policies.tokenizer import Tokenizer


def lm_config(**kw) -> LMConfig:
    args = dict(
        d_model=32,
        num_layers=1,
        num_heads=2,
        dropout=0.0,
        object_points=32,
        object_tokens=2,
        frame_stride=1,
        max_frames=8,
        min_frames=2,
        lambda_temp=1.0,
    )
    args.update(kw)
    return replace(LMConfig(), **args)


@pytest.fixture(scope="session")
def lm_data(tmp_path_factory):
    return build_fake_dataset(tmp_path_factory.mktemp("lm_data"))


@pytest.fixture(scope="session")
def tok_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lm_tok") / "tok"
    Tokenizer.from_config(tiny_config(), seed=0).save(out)
    return str(out)


def _cfg(data, tok, out, **kw) -> LMTrainConfig:
    args = dict(
        data=data,
        tokenizer=tok,
        out=str(out),
        steps=4,
        batch_size=4,
        lr=3e-3,
        val_every=2,
        val_sequences=4,
        seed=1,
        device="cpu",
        search=1,
        progress=False,
    )
    args.update(kw)
    return LMTrainConfig(**args)


@pytest.fixture(scope="session")
def lm_run(lm_data, tok_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("lm_run") / "run"
    res = train_lm(_cfg(lm_data, tok_run, out, steps=6, val_every=3), lm_config())
    return str(out), res


def test_corpus_tokenises_keyframes_and_caches(lm_data, tok_run, tmp_path):
    tok = Tokenizer.load(tok_run)
    _, sha = tokenizer_checksum(tok_run)
    cfg = lm_config(frame_stride=2)
    c = load_corpus(lm_data, "train", tok, sha, cfg, str(tmp_path))
    ds = HaoiLangDataset(lm_data, "train")
    assert len(c) == len(ds)
    T = ds.raw(0)["hand_rot"].shape[0]
    assert c.lengths[0] == int(np.ceil((T - 1) / 2)) + 1
    assert c.tokens.dtype == np.int64 and c.tokens.max() < tok.config.codebook_size
    assert c.points.shape[1:] == (32, 5) and c.joint_feats.shape[1] == 17
    assert "to" in c.task_instruction[0] or "fully" in c.task_instruction[0]
    files = os.listdir(tmp_path)
    assert len(files) == 1 and files[0].startswith("train-")
    again = load_corpus(lm_data, "train", tok, sha, cfg, str(tmp_path))  # from the cache
    np.testing.assert_array_equal(again.tokens, c.tokens)
    assert again.instruction == c.instruction and again.object_keys == c.object_keys
    from policies.lm.evaluation import InstructionRetrieval, grasp_side
    from policies.lm.text_encoder import SentenceEncoder

    r = InstructionRetrieval(c, SentenceEncoder())
    k = r.nearest(c.instruction[3], c.category[3])
    assert c.instruction[k] == c.instruction[3] and c.category[k] == c.category[3]
    assert r.keypoints(k, 9).shape == (9, 21, 3)  # padded with the last frame
    obj = ds.object(0)
    part = obj.joints[int(c.joint[0])].part
    side = grasp_side(c.keypoints[0, : c.lengths[0]], obj, part, ds.raw(0)["start"])
    assert side in ("left", "right", "centre")


def test_the_corpus_reads_the_object_where_the_motion_begins(tok_run, tmp_path):
    """The prompt's object inputs are read at ``object_q[0]``, not at the synthesis's ``start``."""
    from test_tokenizer_fixtures import build_moved_start_dataset

    from haoi_envs.data.schema import motion_start
    from policies.lm.conditioning import object_inputs
    from policies.lm.instruction import facts_vector, parse_instruction

    data = build_moved_start_dataset(tmp_path / "data", 0.2)
    tok = Tokenizer.load(tok_run)
    _, sha = tokenizer_checksum(tok_run)
    cfg = lm_config()
    c = load_corpus(data, "train", tok, sha, cfg, None)
    ds = HaoiLangDataset(data, "train")
    assert len(c) == len(ds) > 0
    for i in range(len(ds)):
        d, j = ds.raw(i), int(c.joint[i])
        q0 = motion_start(d)
        assert abs(float(d["start"][j]) - q0[j]) == pytest.approx(0.2)
        assert c.start[i] == pytest.approx(q0[j])
        oi = object_inputs(ds.object(i), j, q0, cfg.object_points)
        np.testing.assert_allclose(c.points[i], oi.points, atol=1e-6)
        np.testing.assert_allclose(c.joint_feats[i], oi.joint, atol=1e-6)
    # a target's signed change, the facts the model reads, is counted from object_q[0]
    facts = parse_instruction("open the lid to 80 degrees")
    v = facts_vector(facts, float(c.start[0]), float(c.lo[0]), float(c.hi[0]), True)
    assert v[2] == pytest.approx(np.deg2rad(80.0) - motion_start(ds.raw(0))[int(c.joint[0])])


def test_training_runs_logs_and_checkpoints(lm_run):
    out, res = lm_run
    assert res.step == 6 and len(res.losses) == 6 and all(np.isfinite(res.losses))
    for task in ("generation", "prediction", "interpolation"):
        assert 0 <= res.metrics[f"{task}_accuracy"] <= 1 and res.metrics[f"{task}_nll"] > 0
    for f in ("loss_curves.png", "scalars.jsonl", "lm_config.json", "lm_train_config.json"):
        assert os.path.isfile(os.path.join(out, f)), f
    assert os.listdir(os.path.join(out, "tb"))
    tags = {json.loads(ln)["tag"] for ln in open(os.path.join(out, "scalars.jsonl"))}
    assert {"train/nll_per_id", "train/temp", "val/generation_nll"} <= tags
    ck = load_lm_checkpoint(out)
    assert (
        ck.step == 6
        and ck.config.tokenizer_sha256 == tokenizer_checksum(os.path.join(out, "tokenizer"))[1]
    )


def test_the_joint_value_term_trains_and_is_logged(lm_data, tok_run, tmp_path):
    from policies.lm.batches import BatchMaker
    from policies.lm.text_encoder import SentenceEncoder
    from policies.lm.trainer import Objective

    cfg = lm_config(lambda_joint=1.0, lambda_temp=0.0, temp_every=1)
    res = train_lm(_cfg(lm_data, tok_run, tmp_path / "run", steps=3, val_every=3), cfg)
    tags = {json.loads(ln)["tag"] for ln in open(tmp_path / "run" / "scalars.jsonl")}
    assert "train/joint" in tags and "train/temp" not in tags and all(np.isfinite(res.losses))
    # The term reaches the model's weights, and is the decoded joint's error in tolerance units.
    policy = TokenPolicy.load(tmp_path / "run")
    tok = Tokenizer.load(tok_run)
    _, sha = tokenizer_checksum(tok_run)
    config = load_lm_checkpoint(tmp_path / "run").config
    corpus = load_corpus(lm_data, "train", tok, sha, config, str(tmp_path / "cache"))
    batch = BatchMaker(corpus, config, SentenceEncoder(config.max_text_tokens)).make(
        np.arange(4), np.random.default_rng(0), task="generation"
    )
    model = policy.model.train()
    objective = Objective(config, tok, corpus)
    out, _ = model(batch.cond, batch.ids, batch.frames, batch.targets, batch.rows, token_count=1)
    terms = objective.soft_terms(model, out, batch)
    assert set(terms) == {"joint"} and float(terms["joint"].detach()) > 0
    terms["joint"].backward()
    assert model.head.weight.grad is not None and float(model.head.weight.grad.abs().sum()) > 0


def test_resume_gives_the_uninterrupted_run(lm_data, tok_run, tmp_path):
    full = train_lm(_cfg(lm_data, tok_run, tmp_path / "a"), lm_config())
    train_lm(_cfg(lm_data, tok_run, tmp_path / "b", steps=2), lm_config())
    resumed = train_lm(_cfg(lm_data, tok_run, tmp_path / "b"), None)
    assert resumed.step == 4
    np.testing.assert_allclose(full.losses[2:], resumed.losses, rtol=1e-5)
    a = load_lm_checkpoint(tmp_path / "a").model_state
    b = load_lm_checkpoint(tmp_path / "b").model_state
    for k in a:
        torch.testing.assert_close(a[k], b[k])
    with pytest.raises(LMCheckpointError, match="another LMConfig"):
        train_lm(_cfg(lm_data, tok_run, tmp_path / "b", steps=6), lm_config(d_model=64))


def test_runs_refuse_another_tokenizer_and_damaged_files(lm_data, tok_run, lm_run, tmp_path):
    out, _ = lm_run
    other = tmp_path / "other_tok"
    Tokenizer.from_config(tiny_config(), seed=5).save(other)
    run = tmp_path / "run"
    shutil.copytree(out, run)
    with pytest.raises(LMCheckpointError, match="another tokenizer"):
        train_lm(_cfg(lm_data, str(other), run, steps=8), None)
    # The run's own copy of its tokenizer swapped for another: loading refuses it.
    shutil.rmtree(run / "tokenizer")
    shutil.copytree(other / "checkpoints" / os.listdir(other / "checkpoints")[0], run / "tokenizer")
    with pytest.raises(LMCheckpointError, match="tokenizer weights"):
        TokenPolicy.load(run)
    with pytest.raises(LMCheckpointError, match="not a language-model run"):
        TokenPolicy.load(tmp_path)
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    ck = load_lm_checkpoint(bad).path
    with open(os.path.join(ck, "model.safetensors"), "r+b") as f:
        f.seek(100)
        f.write(b"\x00\x01\x02")
    with pytest.raises(LMCheckpointError, match="SHA-256"):
        TokenPolicy.load(bad)
    with pytest.raises(LMCheckpointError, match="format"):
        load_lm_checkpoint(tok_run)  # a tokenizer run is not a language-model run


def test_policy_proposes_dataset_format_sequences(lm_data, lm_run, tmp_path):
    out, _ = lm_run
    policy = TokenPolicy.load(out)
    ds = HaoiLangDataset(lm_data, "test")
    item, obj = ds.raw(0), ds.object(0)
    seqs = policy.propose(item["instruction"], obj, n=3, seed=0)
    again = policy.propose(item["instruction"], obj, n=3, seed=0)
    assert len(seqs) == 3
    for s, t in zip(seqs, again, strict=True):
        assert torch.equal(s.tokens, t.tokens)
        T = s.arrays["hand_rot"].shape[0]
        assert s.arrays["hand_pose"].shape == (T, 45) and s.arrays["keypoints"].shape == (T, 21, 3)
        assert s.arrays["hand_qpos"].shape == (T, 27)
        assert s.arrays["object_q"].shape == (T, obj.num_joints)
        lo, hi = obj.joint_ranges[item["joint"]]
        q = s.arrays["object_q"][:, item["joint"]]
        assert (q >= lo - 1e-6).all() and (q <= hi + 1e-6).all()
        # The period follows the decoded motion (the synthesis' rule), not one fixed value.
        period = decoded_timestep(s.arrays["keypoints"], s.arrays["object_q"], obj, item["joint"])
        assert s.meta["timestep"] == pytest.approx(period)
    for task in ("prediction", "interpolation"):
        r = policy.propose(item["instruction"], obj, task, context=item, n=1, seed=0)[0]
        K = len(policy._context_tokens(item, obj, item["joint"]))
        assert r.tokens.shape == (K, 4) and r.meta["lm_task"] == task
        known = policy._context_tokens(item, obj, item["joint"])
        assert torch.equal(r.tokens[0], known[0])  # the known first frame is kept
        if task == "interpolation":  # the gap's <g> among the known frames' (keep_grasp)
            assert set(r.tokens[:, 0].tolist()) <= set(known[:, 0].tolist())
        else:
            n_known = round(policy.config.prediction_fraction * K)
            assert set(r.tokens[:, 0].tolist()) <= set(known[: max(1, n_known), 0].tolist())
        # Given as frames, the known keyframes are the context's own hand (joined to the
        # generated ones); given as tokens, they are the tokens' decode.
        from policies.lm.prompts import known_frames
        from policies.lm.sequences import keyframe_indices

        cfg = policy.config
        kf = keyframe_indices(len(item["hand_trans"]), cfg.frame_stride, cfg.max_frames)
        at = known_frames(task, K, cfg)
        own = r.arrays["hand_trans"][np.asarray(r.arrays["keyframes"])[at]]
        np.testing.assert_allclose(own, item["hand_trans"][kf[at]], atol=1e-6)
        as_tokens = policy.propose(item["instruction"], obj, task, context=known, n=1, seed=0)[0]
        assert torch.equal(as_tokens.tokens, r.tokens)
        free = policy.propose(item["instruction"], obj, task, context=item, seed=0, follow=False)
        np.testing.assert_array_equal(free[0].arrays["hand_trans"], as_tokens.arrays["hand_trans"])
        assert np.abs(as_tokens.arrays["hand_trans"] - r.arrays["hand_trans"]).max() > 1e-4
    path = seqs[0].save(tmp_path / "s.npz")
    back = load_sequence(path)
    np.testing.assert_array_equal(back["tokens"], seqs[0].arrays["tokens"])
    assert str(back["instruction"]) == item["instruction"]
    with pytest.raises(LMInputError, match="non-empty"):
        policy.propose("  ", obj)
    with pytest.raises(LMInputError, match="needs a context"):
        policy.propose("Open it.", obj, "prediction")
    with pytest.raises(LMInputError, match=r"tokens must be \(K, 4\)"):
        policy.propose("Open it.", obj, "prediction", context=np.zeros((5, 3), np.int64))
    with pytest.raises(Exception, match="Did you mean 'interpolation'"):
        policy.propose("Open it.", obj, "interpolate")


def test_rerank_keeps_the_proposals_closest_to_the_instruction(lm_data, lm_run):
    from policies.lm.rerank import instruction_score

    policy = TokenPolicy.load(lm_run[0])
    ds = HaoiLangDataset(lm_data, "test")
    obj = ds.object(0)
    j = int(ds.raw(0)["joint"])
    lo, hi = (float(v) for v in obj.joint_ranges[j])
    q0 = np.asarray(obj.joint_ranges)[:, 0].copy()
    deg = np.degrees(lo + 0.5 * (hi - lo))
    text = f"Open the {obj.category}'s {obj.joints[j].part} to {deg:.0f} degrees."
    pool = policy.propose(text, obj, n=6, seed=3, joint=j, q_start=q0)
    scores = [instruction_score(p.arrays, text, obj, j, q0) for p in pool]
    best = policy.propose(text, obj, n=2, seed=3, joint=j, q_start=q0, rerank=3)
    got = [instruction_score(p.arrays, text, obj, j, q0) for p in best]
    assert got == sorted(scores)[:2]  # the two best of the same six draws, best first
    # a proposal ending on the asked value scores 0; 10 degrees off scores 2 (tolerance 5)
    # (a hand with a fingertip on the moved part at every frame: no hold gap)
    from policies.lm.rerank import HOLD_UNIT_M, hold_gap

    target = np.radians(round(deg))
    q_end = np.clip(np.full(obj.num_joints, target), *np.asarray(obj.joint_ranges).T)
    pc = obj.sample_point_cloud(256, q=q_end, seed=0)
    tip = pc.points[pc.part_id == obj.part_index(obj.joints[j].part)][0]
    arrays = {"object_q": np.repeat(q_end[None], 3, 0), "keypoints": np.tile(tip, (3, 21, 1))}
    assert hold_gap(arrays, obj, j) == 0.0
    assert instruction_score(arrays, text, obj, j, q0) == pytest.approx(0.0, abs=1e-6)
    if obj.joints[j].type == "revolute" and target + np.radians(10) <= hi:
        off = dict(arrays, object_q=arrays["object_q"] + np.radians(10))
        gap = hold_gap(off, obj, j)  # the part turned away from the hand
        want = 2.0 + gap / HOLD_UNIT_M
        assert instruction_score(off, text, obj, j, q0) == pytest.approx(want, rel=0.05)
    # a hand left behind while the part moves away: the gap is the distance it is left at
    q_far = np.asarray(obj.joint_ranges)[:, 0].copy()
    k = obj.part_index(obj.joints[j].part)
    a = obj.sample_point_cloud(256, q=q_end, seed=0)
    b = obj.sample_point_cloud(256, q=q_far, seed=0)
    pa, pb = a.points[a.part_id == k], b.points[b.part_id == k]
    far = int(np.argmax(np.linalg.norm(pa - pb, axis=1)))  # the point the motion carries most
    stay = {
        "object_q": np.stack([q_end] * 4 + [q_far] * 4),
        "keypoints": np.tile(pa[far], (8, 21, 1)),
    }
    left = float(obj.part_signed_distances(pa[far][None], q_far)[k, 0])
    assert left > 0.03  # the fixture's part moves away from where the hand stays
    assert hold_gap(stay, obj, j) == pytest.approx(left - 0.015, abs=2e-3)
    with pytest.raises(LMInputError, match="rerank"):
        policy.propose(text, obj, rerank=0)


def test_physics_check_reads_where_the_joint_got_to(lm_data):
    ds = HaoiLangDataset(lm_data, "test")
    item = ds.raw(0)
    far = dict(item)
    far["hand_qpos"] = np.repeat(item["hand_qpos"][:1], len(item["hand_qpos"]), 0).copy()
    far["hand_qpos"][:, 2] += 1.0  # the hand a metre above: the object cannot move
    j = int(item["joint"])
    start = float(item["object_q"][0, j])
    still = physics_check(
        far, item["category"], item["instance"], item["variant"] or None, target=start
    )
    assert still.success and abs(still.reached - start) < 1e-3 and still.contacts == 0
    moved = physics_check(
        far, item["category"], item["instance"], item["variant"] or None, target=start + 0.5
    )
    assert not moved.success and not moved.moved_right_way
    assert moved.error == pytest.approx(0.5, abs=1e-3)


def test_token_policy_runs_an_episode_in_a_registered_env(lm_run):
    import gymnasium as gym

    out, _ = lm_run
    policy = TokenPolicy.load(out)
    env = gym.make("haoi_envs/Laptop-MANO-v0", instance=1, max_episode_steps=30)
    ep = policy.run_episode(env, seed=0)
    assert isinstance(ep["success"], bool) and 1 <= ep["steps"] <= 30
    assert ep["instruction"].startswith("Open the laptop")
    assert ep["plan"].arrays["hand_qpos"].shape[1] == 27
    env.close()


class _LineEnv:
    """A stand-in env whose moved joint sits at the wrist target's x (one actuator per hand
    coordinate), for the tracking loop alone."""

    def __init__(self, goal: float, tolerance: float):
        from types import SimpleNamespace

        self.model = SimpleNamespace(opt=SimpleNamespace(timestep=0.01))
        self.frame_skip, self.wrist_step = 1, np.full(6, 1.0)
        self.task = SimpleNamespace(instruction="Move it.", tolerance=tolerance)
        self.goal, self.q, self.unwrapped = goal, 0.0, self

    def reset(self, seed=None, options=None):
        self.q = float(options["hand_qpos"][0])
        return None, {}

    def actuator_targets(self, qpos):
        return np.asarray(qpos, dtype=np.float64)

    def tracking_action(self, target):
        return np.asarray(target)

    def wrist_lag(self, target):
        return 0.0

    def step(self, action):
        self.q = float(action[0])
        err = abs(self.q - self.goal)
        return None, 0.0, False, False, {"success": err <= self.task.tolerance, "joint_error": err}


def test_the_plan_stops_at_the_goal_and_holds():
    """A plan that ends past the goal (inside the tolerance) stops once the joint is well within
    it; with ``stop_at_goal=False`` every frame is tracked."""
    from types import SimpleNamespace

    from haoi_envs.data.schema import HAND_QPOS, TIMESTEP
    from policies.lm.tracking import STOP_FRACTION, track_plan

    qpos = np.zeros((23, 6))
    qpos[:, 0] = np.linspace(0.0, 1.1, 23)  # 0.05 per frame, ending 0.1 past the goal 1.0
    plan = SimpleNamespace(arrays={HAND_QPOS: qpos}, meta={TIMESTEP: 0.01})
    tol = 0.15
    env = _LineEnv(goal=1.0, tolerance=tol)
    full = track_plan(env, plan, 0, None, hold_steps=5, stop_at_goal=False)
    assert env.q == pytest.approx(1.1) and full["success"]
    stopped = track_plan(env, plan, 0, None, hold_steps=5)
    assert abs(env.q - 1.0) <= STOP_FRACTION * tol and stopped["success"]
    assert stopped["steps"] < full["steps"]
    assert stopped["joint_error"] == pytest.approx(abs(env.q - 1.0))
    # A plan that never comes near the goal is tracked to its end either way.
    far = _LineEnv(goal=5.0, tolerance=tol)
    assert track_plan(far, plan, 0, None, 5)["steps"] == full["steps"]
    assert far.q == pytest.approx(1.1)


def _generate_args(run, out, *extra):
    from policies.lm.cli import register_generate

    p = argparse.ArgumentParser()
    register_generate(p.add_subparsers())
    return p.parse_args(["generate", *extra, "--run", run, "--out", str(out)])


def test_haoi_generate_writes_samples_and_refuses_bad_input(lm_run, tmp_path, capsys):
    out, _ = lm_run
    dest = tmp_path / "gen"
    args = _generate_args(
        out,
        dest,
        "Open the laptop's screen to 60 degrees.",
        "--n",
        "2",
        "--instance",
        "1",
        "--physics",
        "--video",
    )
    assert args.func(args) == 0
    summary = json.loads((dest / "summary.json").read_text())
    assert summary["category"] == "laptop" and len(summary["samples"]) == 2
    assert {"physics_success", "physics_reached"} <= set(summary["samples"][0])
    assert summary["samples"][1]["video"] == "sample_1.mp4"
    assert (dest / "sample_1.mp4").stat().st_size > 1000
    s0 = load_sequence(dest / "sample_0.npz")
    assert s0["tokens"].dtype == np.int64 and s0["tokens"].shape[1] == 4
    before = (dest / "sample_0.npz").read_bytes()
    with pytest.raises(Exception, match="exists; pass --overwrite"):
        args.func(args)
    assert (dest / "sample_0.npz").read_bytes() == before
    pred = _generate_args(
        out,
        tmp_path / "p",
        "Open the laptop's screen by 20 degrees.",
        "--task",
        "prediction",
        "--context",
        str(dest / "sample_0.npz"),
        "--n",
        "1",
        "--instance",
        "1",
    )
    assert pred.func(pred) == 0
    text = "With the palm facing down, open the laptop's screen by 20 degrees."
    free = _generate_args(out, tmp_path / "f", text, "--free-orientation", "--instance", "1")
    assert free.free_orientation and free.func(free) == 0
    assert (tmp_path / "f" / "sample_0.npz").is_file()
    for text, extra, match in (
        ("Open it to 40 degrees.", [], "pass --category"),
        ("   ", ["--category", "laptop"], "empty"),
        ("Open the lamp.", ["--category", "lamp"], "Did you mean"),
        ("Open the laptop.", ["--instance", "999"], "unknown instance 999"),
    ):
        a = _generate_args(out, tmp_path / "x", text, *extra)
        with pytest.raises(Exception, match=match):
            a.func(a)
    bad = tmp_path / "bad.npz"
    np.savez(bad, tokens=np.zeros((4, 3), np.int64))
    a = _generate_args(
        out,
        tmp_path / "y",
        "Open the laptop's screen by 20 degrees.",
        "--task",
        "interpolation",
        "--context",
        str(bad),
    )
    with pytest.raises(LMInputError, match=r"\(K, 4\)"):
        a.func(a)
    notnpz = tmp_path / "text.npz"
    notnpz.write_text("not an archive")
    a = _generate_args(
        out,
        tmp_path / "z",
        "Open the laptop's screen by 20 degrees.",
        "--task",
        "interpolation",
        "--context",
        str(notnpz),
    )
    with pytest.raises(LMInputError, match=r"not a readable \.npz"):
        a.func(a)


def test_hf_backbone_two_stages_on_a_tiny_llama(lm_data, tok_run, tmp_path):
    pytest.importorskip("peft")
    from policies.lm.hf_backbone import HFManipulationLM, tiny_llama

    llama = tiny_llama()
    model_dir = tmp_path / "llama"
    llama.save_pretrained(model_dir)
    cfg = lm_config(backbone="hf", hf_model_dir=str(model_dir), lambda_temp=0.0)
    run = tmp_path / "hf"
    a = train_lm(_cfg(lm_data, tok_run, run, steps=2, stage="align"), cfg)
    assert a.step == 2 and np.isfinite(a.losses).all()
    # Stage 2 starts from stage 1's weights with LoRA adapters; its own step counter.
    b = train_lm(_cfg(lm_data, tok_run, run, steps=2, stage="instruct"), None)
    assert b.step == 2 and np.isfinite(b.losses).all()
    m = HFManipulationLM(cfg, stage="instruct", model=tiny_llama())
    trainable = {n for n, p in m.named_parameters() if p.requires_grad}
    assert trainable and all("lora_" in n for n in trainable)
    s1 = HFManipulationLM(cfg, stage="align", model=tiny_llama())
    names = {n for n, p in s1.named_parameters() if p.requires_grad}
    assert any("embed_tokens" in n for n in names) and not any("layers" in n for n in names)
    policy = TokenPolicy.load(run)
    ds = HaoiLangDataset(lm_data, "test")
    seqs = policy.propose(ds.raw(0)["instruction"], ds.object(0), n=2, seed=0)
    assert seqs[0].tokens.shape[1] == 4


def test_env_surface_the_policy_relies_on():
    import gymnasium as gym

    import haoi_envs.envs as envs
    from haoi_envs.errors import InvalidArgumentError

    assert callable(envs.dm_env_view.load)  # reachable without importing the submodule first
    env = gym.make("haoi_envs/Scissors-MANO-v0", instance=0, obs_mode="state+points").unwrapped
    obs, _ = env.reset(seed=0)
    assert "scissors' " in env.task.instruction and "scissors's" not in env.task.instruction
    q = env.data.qpos[env.scene.hand_qpos_adr].copy()
    t = env.actuator_targets(q)
    np.testing.assert_allclose(t, np.clip(q, *env.scene.ctrl_range.T), atol=1e-9)
    a = env.tracking_action(t)
    assert np.abs(a[:6]).max() < 1e-6 and env.wrist_lag(t) < 1e-6
    nxt, *_ = env.step(a)
    assert nxt["point_labels"] is not obs["point_labels"]
    with pytest.raises(InvalidArgumentError, match="numbers in"):
        env.step(["a"] * env.action_space.shape[0])
    env.close()


def _grasp_setup(lm_data, lm_run):
    """(policy, object, joint, closed start (J,), probe (columns,) start-state tokens)."""
    policy = TokenPolicy.load(lm_run[0])
    ds = HaoiLangDataset(lm_data, "test")
    obj = ds.object(0)
    j = int(ds.raw(0)["joint"])
    q0 = np.asarray(obj.joint_ranges)[:, 0].copy()
    return policy, obj, j, q0, policy._start_tokens(obj, j, q0)[0]


def test_the_grasp_is_drawn_on_the_side_the_words_name(lm_data, lm_run):
    from haoi_envs.errors import HaoiError
    from policies.lm.decode_rules import DecodeRules, first_frame_misses, grasp_mask_of
    from policies.lm.generate import generate
    from policies.lm.instruction import parse_instruction
    from policies.lm.side_constraint import hand_location, side_mask

    policy, obj, j, q0, probe = _grasp_setup(lm_data, lm_run)
    vocab, tok = policy.model.vocab, policy.tokenizer
    assert side_mask(tok, vocab, obj, j, q0, None, probe) is None
    with pytest.raises(HaoiError, match="centre"):  # the valid choices are named
        side_mask(tok, vocab, obj, j, q0, "center-left", probe)
    # Where every <g> entry would hold the part, decoded with the probe's other columns.
    rows = probe.reshape(1, -1).repeat(vocab.codebook_size, 1)
    rows[:, 0] = torch.arange(vocab.codebook_size)
    kp = tok.decode(rows, obj, joint=j).keypoints.numpy()
    where = np.asarray(hand_location(kp.mean(1), obj, obj.joints[j].part, q0))
    part = obj.joints[j].part
    reached = 0
    for side in ("left", "right", "centre"):
        mask = side_mask(tok, vocab, obj, j, q0, side, probe)
        if not (where == side).any():
            assert mask is None  # a side no entry reaches leaves the grasp free
            continue
        assert mask is not None and mask.shape == (vocab.size,)
        g_ids = torch.nonzero(mask).squeeze(1) - vocab.offset(0)
        assert np.array_equal(g_ids.numpy(), np.flatnonzero(where == side))
        reached += 1
        text = f"Grab the {part} {LOCATION[side]} and open it by 20 degrees."
        assert parse_instruction(text).side == side
        seqs = policy.propose(text, obj, n=4, seed=0, joint=j, q_start=q0)
        firsts = first_frame_misses(
            tok, obj, j, q0, [torch.as_tensor(s.tokens) for s in seqs], DecodeRules(side=side)
        )
        for seq, miss in zip(seqs, firsts, strict=True):
            # its own first frame holds on the side, or its <g> does with the probe hand
            assert miss == 0 or where[int(seq.arrays["tokens"][0, 0])] == side
    assert reached >= 2  # the untrained tokenizer's entries spread over more than one side
    # The second pass: an output whose own first frame holds elsewhere gets a mask built with
    # that frame's other tokens; one already on the side gets none.
    on = next(s for s in ("left", "right", "centre") if (where == s).any())
    first = rows[int(np.flatnonzero(where == on)[0])]
    out = torch.stack([first, first])  # a two-keyframe output starting on ``on``
    assert first_frame_misses(tok, obj, j, q0, [out], DecodeRules(side=on)) == [0]
    off = [s for s in ("left", "right", "centre") if s != on]
    for s in off:
        rules = DecodeRules(side=s)
        assert first_frame_misses(tok, obj, j, q0, [out], rules) == [1]
        again = grasp_mask_of(tok, vocab, obj, j, q0, first, rules)
        expect = side_mask(tok, vocab, obj, j, q0, s, first)
        if expect is None or bool(expect[vocab.offset(0) : vocab.offset(1)].all()):
            assert again is None
        else:
            assert again is not None and torch.equal(again, expect)
    # A mask that allows none of the grammar's ids leaves the row free.
    from policies.lm.conditioning import conditioning, object_inputs
    from policies.lm.prompts import build_prompt

    cond = conditioning(
        [object_inputs(obj, j, q0, policy.config.object_points)], ["Open it."], policy.encoder,
        policy.config,
    )  # fmt: skip
    prompt = build_prompt("generation", probe[None], vocab)
    none = torch.zeros(vocab.size, dtype=torch.bool)
    a = generate(policy.model, cond, [prompt], seed=5)[0]
    b = generate(policy.model, cond, [prompt], seed=5, grasp_mask=none)[0]
    assert torch.equal(a, b)


LOCATION = {"left": "on the left", "right": "on the right", "centre": "in the middle"}


def test_the_grasp_is_drawn_at_the_region_the_words_name(lm_data, lm_run):
    """With a region named, the grasp's <g> mask allows the entries whose hand holds a region of
    that label, and proposals start there (or their <g> does with the probe hand)."""
    from policies.lm.decode_rules import DecodeRules, first_frame_misses, rules_for
    from policies.lm.region_constraint import hand_regions, part_regions

    policy, obj, j, q0, probe = _grasp_setup(lm_data, lm_run)
    vocab, tok = policy.model.vocab, policy.tokenizer
    part = obj.joints[j].part
    labels = sorted({g.label for g in part_regions(obj, part)})
    assert len(labels) >= 2  # the fixture's laptop screen or box lid: a front edge and corners
    rows = probe.reshape(1, -1).repeat(vocab.codebook_size, 1)
    rows[:, 0] = torch.arange(vocab.codebook_size)
    kp = tok.decode(rows, obj, joint=j).keypoints.numpy()
    at = np.asarray(hand_regions(kp, obj, j, q0))
    tried = 0
    for label in labels:
        if not (at == label).any() or (at == label).all():
            continue
        tried += 1
        text = f"Grab the {part} by its {label} and open it by 20 degrees."
        rules = rules_for(tok, vocab, obj, j, q0, text, probe, 64)
        assert rules.region == label and rules.side is None
        g_ids = torch.nonzero(rules.grasp_mask).squeeze(1) - vocab.offset(0)
        assert np.array_equal(g_ids.numpy(), np.flatnonzero(at == label))
        free = rules_for(tok, vocab, obj, j, q0, text, probe, 64, keep_side=False)
        assert free.region is None and free.grasp_mask is None
        seqs = policy.propose(text, obj, n=4, seed=0, joint=j, q_start=q0)
        misses = first_frame_misses(
            tok, obj, j, q0, [torch.as_tensor(s.tokens) for s in seqs], DecodeRules(region=label)
        )
        # Their own first keyframes hold the region (the second pass redraws those that do not).
        assert sum(m == 0 for m in misses) >= 3
    assert tried >= 1


class _TurnedTokenizer:
    """A tokenizer whose decoded wrist rotation is set by each frame's <g> (column 0) from a
    table, so a test decides which way each entry's hand faces."""

    def __init__(self, tokenizer, rots: np.ndarray):
        self._tok, self._rots = tokenizer, torch.as_tensor(rots, dtype=torch.float32)

    def decode(self, tokens, obj, **kw):
        from dataclasses import replace as _replace

        out = self._tok.decode(tokens, obj, **kw)
        return _replace(out, rot=self._rots[tokens[..., 0].long()].reshape(out.rot.shape))

    def __getattr__(self, name):
        return getattr(self._tok, name)


def _turned_setup(lm_data, lm_run, install: bool):
    """:func:`_grasp_setup` with a :class:`_TurnedTokenizer` of random wrist rotations (set as
    the policy's with ``install``): (policy, obj, joint, q0, probe, tokenizer, (V,) palms)."""
    from scipy.spatial.transform import Rotation

    from policies.lm.orientation_constraint import hand_orientations

    policy, obj, j, q0, probe = _grasp_setup(lm_data, lm_run)
    rots = Rotation.random(policy.model.vocab.codebook_size, random_state=3).as_rotvec()
    tok = _TurnedTokenizer(policy.tokenizer, rots)
    if install:
        policy.tokenizer = tok
    palms = np.asarray([p for p, _ in hand_orientations(rots)])
    return policy, obj, j, q0, probe, tok, palms


def test_the_grasp_faces_the_way_the_words_say(lm_data, lm_run):
    """With a palm direction named, the grasp's <g> mask allows the entries whose decoded hand
    faces that way, and proposals start so; the fallbacks keep where before how."""
    from policies.lm.decode_rules import (
        DecodeRules,
        _where_tiers,
        first_frame_misses,
        grasp_mask_of,
        rules_for,
    )
    from policies.lm.orientation_constraint import HandOrientation

    policy, obj, j, q0, probe, tok, palms = _turned_setup(lm_data, lm_run, install=True)
    vocab = policy.model.vocab
    for palm, phrase in (("up", "palm up"), ("back", "palm facing the object")):
        assert 0 < (palms == palm).sum() < len(palms)
        text = f"With the {phrase}, open it by 20 degrees."
        rules = rules_for(tok, vocab, obj, j, q0, text, probe, 64)
        assert rules.orientation == HandOrientation(palm, None) and rules.side is None
        g_ids = torch.nonzero(rules.grasp_mask).squeeze(1) - vocab.offset(0)
        assert np.array_equal(g_ids.numpy(), np.flatnonzero(palms == palm))
        off = rules_for(tok, vocab, obj, j, q0, text, probe, 64, keep_orientation=False)
        assert off.orientation is None and off.grasp_mask is None
        free = rules_for(tok, vocab, obj, j, q0, text, probe, 64, keep_side=False)
        assert free.orientation is None and free.grasp_mask is None
        seqs = policy.propose(text, obj, n=4, seed=0, joint=j, q_start=q0)
        first = [int(s.arrays["tokens"][0, 0]) for s in seqs]
        assert all(palms[g] == palm for g in first)
        misses = first_frame_misses(
            tok, obj, j, q0, [torch.as_tensor(s.tokens) for s in seqs], DecodeRules(
                orientation=rules.orientation
            ),
        )  # fmt: skip
        assert misses == [0, 0, 0, 0]
        # The second pass's mask for a first frame facing another way: the entries that face
        # the named way with that frame's other tokens.
        other = probe.clone()
        other[0] = int(np.flatnonzero(palms != palm)[0])
        only = DecodeRules(orientation=rules.orientation)
        assert first_frame_misses(tok, obj, j, q0, [other[None]], only) == [1]
        again = grasp_mask_of(tok, vocab, obj, j, q0, other, only)
        assert again is not None
        again_ids = torch.nonzero(again).squeeze(1) - vocab.offset(0)
        assert np.array_equal(again_ids.numpy(), np.flatnonzero(palms == palm))
    # The fallback order: where-rules first, the orientation kept with each where it can be.
    t, f = np.array([True, False]), np.array([False, True])
    checks = {"side": t, "region": np.ones(2, bool), "orientation": f, "reach": t}
    rules = DecodeRules(side="left", orientation=HandOrientation("up"))
    tiers = _where_tiers(checks, rules)
    assert [x.tolist() for x in tiers] == [[False, False], [True, False], [False, True]]
    assert _where_tiers(checks, DecodeRules()) == []
    # Without an orientation, the tiers are the region rule's: side and region, region, side.
    c = {"side": np.array([1, 1, 0, 0], bool), "region": np.array([1, 0, 1, 0], bool)}
    c["orientation"] = np.array([0, 1, 1, 1], bool)
    as_lists = [x.tolist() for x in _where_tiers(c, DecodeRules(side="left", region="top"))]
    assert as_lists == [[True, False, False, False], [True, False, True, False],
                        [True, True, False, False]]  # fmt: skip
    assert [x.tolist() for x in _where_tiers(c, DecodeRules(side="left"))] == [
        [True, True, False, False]
    ]
    every = DecodeRules(side="left", region="top", orientation=HandOrientation("up"))
    got = [x.tolist() for x in _where_tiers(c, every)]
    s, r, o = c["side"], c["region"], c["orientation"]
    expect = [s & r & o, s & r, r & o, r, s & o, s, o]  # the seven tiers, best first
    assert got == [x.tolist() for x in expect]


def test_words_whose_region_lies_off_the_named_side_keep_the_side(lm_data, lm_run, monkeypatch):
    """A region that lies only off the named side ("the handle on the left" of a door whose
    handle is on its right) contradicts the words' side: the side is kept, the region dropped."""
    from haoi_envs.objects import make_object
    from policies.lm.decode_rules import rules_for
    from policies.lm.region_constraint import region_locations
    from policies.lm.side_constraint import part_locations

    laptop = make_object("laptop", 0)
    q = np.asarray(laptop.joint_ranges)[:, 0]
    assert region_locations(laptop, "screen", "corner", q) == {"left", "right"}  # one each side
    assert region_locations(laptop, "screen", "front edge", q) == {"left", "right", "centre"}
    assert region_locations(laptop, "screen", "hinge", q) == set()  # no such region
    policy, *_ = _grasp_setup(lm_data, lm_run)
    tok, vocab = policy.tokenizer, policy.model.vocab
    door = make_object("cabinet", 0)
    q0 = np.asarray(door.joint_ranges)[:, 0].copy()
    probe = policy._start_tokens(door, 0, q0)[0]
    at = region_locations(door, "door", "handle", q0)
    assert len(at) == 1  # a door's handle is at one of its edges
    on = next(iter(at))
    off = "left" if on == "right" else "right"
    for side, region in ((on, "handle"), (off, None)):
        text = f"Grab the door's handle {LOCATION[side]} and open it by 20 degrees."
        rules = rules_for(tok, vocab, door, 0, q0, text, probe, 64)
        assert (rules.side, rules.region) == (side, region)
        free = rules_for(tok, vocab, door, 0, q0, text, probe, 64, keep_side=False)
        assert (free.side, free.region) == (None, None)
    # A side the part itself lacks (too narrow to have sides) cannot be held: the region stays.
    from policies.lm import side_constraint

    assert part_locations(door, "door", q0) >= {"left", "right"}
    monkeypatch.setattr(side_constraint, "part_locations", lambda *a: {"centre"})
    text = f"Grab the door's handle {LOCATION[off]} and open it by 20 degrees."
    kept = rules_for(tok, vocab, door, 0, q0, text, probe, 64)
    assert (kept.side, kept.region) == (off, "handle")


def test_a_redraw_that_breaks_a_less_important_rule_is_kept(lm_data, lm_run, monkeypatch):
    """Outputs breaking as many grasp rules are ranked by which (RULE_ORDER): on the named side
    facing the wrong way beats facing the named way on the other side."""
    from policies.lm import decode_rules as dr
    from policies.lm.orientation_constraint import HandOrientation
    from policies.lm.side_constraint import hand_location

    policy, obj, j, q0, probe, tok, palms = _turned_setup(lm_data, lm_run, install=False)
    vocab = policy.model.vocab
    rows = probe.reshape(1, -1).repeat(vocab.codebook_size, 1)
    rows[:, 0] = torch.arange(vocab.codebook_size)
    kp = tok.decode(rows, obj, joint=j).keypoints.numpy()
    where = np.asarray(hand_location(kp.mean(1), obj, obj.joints[j].part, q0))
    pair = next(
        (
            (s, p)
            for s in ("left", "right", "centre")
            for p in sorted(set(palms))
            if ((where == s) & (palms != p)).any() and ((where != s) & (palms == p)).any()
        ),
        None,
    )
    assert pair is not None, "no <g> entries on one side facing one way and elsewhere the other"
    side, palm = pair
    a = int(np.flatnonzero((where == side) & (palms != palm))[0])  # the side, the wrong way
    b = int(np.flatnonzero((where != side) & (palms == palm))[0])  # the named way, elsewhere
    rules = dr.DecodeRules(side=side, orientation=HandOrientation(palm))
    outs = [rows[a][None], rows[b][None], rows[a][:0]]  # the last is empty
    broken = dr.first_frame_broken(tok, obj, j, q0, outs, rules)
    assert broken.shape == (3, len(dr.RULE_ORDER))
    at = {n: k for k, n in enumerate(dr.RULE_ORDER)}
    assert np.flatnonzero(broken[0]).tolist() == [at["orientation"]]
    assert np.flatnonzero(broken[1]).tolist() == [at["side"]]
    assert not broken[2].any()
    row = dr.RowRules(rules, obj, j, q0)
    miss_a, miss_b, miss_empty = dr._misses(tok, outs, [row] * 3)
    assert miss_a[0] == miss_b[0] == 1
    assert miss_a < miss_b < miss_empty  # an empty output is never kept over one with frames
    # The loop itself: the first draw is b; its redraw, a, breaks as many rules but a less
    # important one, and is kept (a count alone would keep b).
    from types import SimpleNamespace

    from policies.lm.generate import SamplingConfig

    draws = iter([[rows[b][None]], [rows[a][None]], [rows[a][None]]])
    masks = []

    def fake_generate(model, cond, prompts, sampling, seed, grasp_mask=None, constraints=None):
        masks.append(grasp_mask)
        return next(draws)

    monkeypatch.setattr(dr, "generate", fake_generate)
    cond = SimpleNamespace(take=lambda idx: cond)
    got = dr.generate_rows_with_rules(policy.model, tok, cond, [None], SamplingConfig(), 0, [row])
    assert torch.equal(got[0], rows[a][None])
    assert len(masks) >= 2 and masks[0] is None and masks[1] is not None  # the redraw masked


def test_fingertips_within_reach_of_the_moved_part(lm_data):
    from policies.lm.reach_constraint import REACH_M, fingertip_distances, reach_ok

    ds = HaoiLangDataset(lm_data, "test")
    obj, item = ds.object(0), ds.raw(0)
    part = obj.joints[int(item["joint"])].part
    q = np.asarray(item["start"], dtype=np.float64)
    k = obj.part_index(part)
    surface = obj.sample_point_cloud(256, q=q, seed=0)
    tip = surface.points[surface.part_id == k][0]  # a point on the part's surface
    hand = np.zeros((2, 21, 3)) + tip + np.array([0.3, 0.3, 0.3])  # far from everything
    hand[0, 8] = tip  # the index fingertip of hand 0 on the surface
    d = fingertip_distances(hand, obj, part, q)
    assert abs(d[0]) < 2e-3 and d[1] > 0.2
    assert reach_ok(hand, obj, part, q).tolist() == [True, False]
    assert reach_ok(hand, obj, part, q, reach=float(d[1]) + 1e-6).tolist() == [True, True]
    assert REACH_M == 0.015


def _outward_normals(obj, k, points, q, step=1e-4):
    """(N, 3) unit gradients of part k's signed distance at points (the test's own reading)."""
    sdf = obj.part_signed_distances
    g = np.stack([sdf(points + e, q)[k] - sdf(points - e, q)[k] for e in np.eye(3) * step], 1)
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def test_keypoints_on_the_pushing_side_of_the_moved_part(lm_data):
    from policies.lm.reach_constraint import push_ok, pushing_distances

    ds = HaoiLangDataset(lm_data, "test")
    obj, item = ds.object(0), ds.raw(0)
    j = int(item["joint"])
    spec = obj.joints[j]
    q = np.asarray(item["start"], dtype=np.float64)
    k = obj.part_index(spec.part)
    cloud = obj.sample_point_cloud(512, q=q, seed=0)
    surface = cloud.points[cloud.part_id == k].astype(np.float64)
    normal = _outward_normals(obj, k, surface, q)
    axis = obj.joint_axis_world(j, q)
    if spec.type == "revolute":
        vel = np.cross(axis, surface - obj.joint_origin_world(j, q))
    else:
        vel = np.broadcast_to(axis, surface.shape)
    cos = np.einsum("ij,ij->i", normal, vel) / np.linalg.norm(vel, axis=1)
    # A face the opening motion moves away from (the hand there pushes it open) and one it
    # moves into.
    behind, ahead = int(np.argmin(cos)), int(np.argmax(cos))
    assert cos[behind] < -0.9 and cos[ahead] > 0.9
    hands = np.zeros((2, 21, 3)) + surface[0] + 0.3  # every keypoint far from the object
    hands[0, 8] = surface[behind] + 0.005 * normal[behind]  # 5 mm out, on the opening's side
    hands[1, 8] = surface[ahead] + 0.005 * normal[ahead]
    opening = pushing_distances(hands, obj, j, q, 1.0)
    closing = pushing_distances(hands, obj, j, q, -1.0)
    assert opening[0] == pytest.approx(0.005, abs=1e-3) and opening[1] > 0.2
    assert closing[1] == pytest.approx(0.005, abs=1e-3) and closing[0] > 0.2
    assert push_ok(hands, obj, j, q, 1.0).tolist() == [True, False]
    assert push_ok(hands, obj, j, q, np.array([-1.0, -1.0])).tolist() == [False, True]
    assert push_ok(hands, obj, j, q, np.array([1.0, -1.0])).tolist() == [True, True]
    assert push_ok(hands, obj, j, q, 1.0, reach=0.004).tolist() == [False, False]


def test_the_pushing_side_follows_the_words_or_the_output(lm_data, lm_run):
    from policies.lm.decode_rules import DecodeRules, motion_ways, rules_for

    policy, obj, j, q0, probe = _grasp_setup(lm_data, lm_run)
    vocab, tok = policy.model.vocab, policy.tokenizer
    lo, hi = (float(v) for v in obj.joint_ranges[j])
    rules = rules_for(tok, vocab, obj, j, q0, "Open it fully.", probe, 64)
    assert rules.push and rules.way == 1.0
    assert not rules_for(tok, vocab, obj, j, q0, "Open it fully.", probe, 64, keep_push=False).push
    assert not rules_for(tok, vocab, obj, j, q0, "Open it fully.", probe, 64, keep_reach=False).push
    assert rules_for(tok, vocab, obj, j, q0, "Move it.", probe, 64).way is None
    # Two outputs whose last keyframe's <j> decodes above and at the start.
    col = vocab.token_names.index("j")
    rows = probe.reshape(1, -1).repeat(vocab.codebook_size, 1)
    rows[:, col] = torch.arange(vocab.codebook_size)
    axis = obj.joint_axis_world(j, None)
    values = tok.decode(rows, obj, joint=j).joint_vec.numpy() @ (axis / np.linalg.norm(axis))
    up = int(np.argmax(values))
    assert values[up] > q0[j]
    outputs = [torch.stack([probe, rows[up]]), probe[None]]
    free = DecodeRules(reach=0.015, push=True)
    assert motion_ways(tok, obj, j, q0, outputs, free).tolist() == [1.0, 0.0]
    said = DecodeRules(reach=0.015, push=True, way=-1.0)
    assert motion_ways(tok, obj, j, q0, outputs, said).tolist() == [-1.0, -1.0]
    assert motion_ways(tok, obj, j, q0, outputs, DecodeRules(reach=0.015)).tolist() == [0.0, 0.0]
    assert lo <= q0[j] < hi


def test_outputs_out_of_reach_are_drawn_again_with_entries_that_reach(lm_data, lm_run):
    from policies.lm.decode_rules import (
        DecodeRules,
        first_frame_misses,
        generate_with_rules,
        grasp_mask_of,
    )
    from policies.lm.reach_constraint import fingertip_distances, reach_ok

    policy, obj, j, q0, probe = _grasp_setup(lm_data, lm_run)
    vocab, tok = policy.model.vocab, policy.tokenizer
    rows = probe.reshape(1, -1).repeat(vocab.codebook_size, 1)
    rows[:, 0] = torch.arange(vocab.codebook_size)
    kp = tok.decode(rows, obj, joint=j).keypoints.numpy()
    # The untrained tokenizer's hands lie far from the part: a reach that half the entries meet.
    reach = float(np.median(fingertip_distances(kp, obj, obj.joints[j].part, q0)))
    ok = reach_ok(kp, obj, obj.joints[j].part, q0, reach=reach)
    assert 0 < ok.sum() < len(ok)
    rules = DecodeRules(reach=reach)
    assert first_frame_misses(tok, obj, j, q0, list(rows[:, None]), rules) == [
        int(not o) for o in ok
    ]
    mask = grasp_mask_of(tok, vocab, obj, j, q0, probe, rules)
    assert mask is not None
    g_ids = torch.nonzero(mask).squeeze(1) - vocab.offset(0)
    assert np.array_equal(g_ids.numpy(), np.flatnonzero(ok))
    assert grasp_mask_of(tok, vocab, obj, j, q0, probe, DecodeRules(reach=1.0)) is None  # all do
    from policies.lm.conditioning import conditioning, object_inputs
    from policies.lm.generate import SamplingConfig
    from policies.lm.prompts import build_prompt

    cond = conditioning(
        [object_inputs(obj, j, q0, policy.config.object_points)] * 6, ["Open it."] * 6,
        policy.encoder, policy.config,
    )  # fmt: skip
    prompt = build_prompt("generation", probe[None], vocab)
    s = SamplingConfig()
    free = generate_with_rules(policy.model, tok, cond, prompt, s, 3, DecodeRules(), obj, j, q0)
    kept = generate_with_rules(policy.model, tok, cond, prompt, s, 3, rules, obj, j, q0)
    before = first_frame_misses(tok, obj, j, q0, free, rules)
    after = first_frame_misses(tok, obj, j, q0, kept, rules)
    assert all(a <= b for a, b in zip(after, before, strict=True))  # never a worse grasp
    assert sum(after) < sum(before)  # some out of reach drawn again within it
    for f, k, b in zip(free, kept, before, strict=True):
        if b == 0:
            assert torch.equal(f, k)  # an output within reach is kept as drawn


def test_generated_wrist_is_carried_with_the_part(lm_data, lm_run):
    from scipy.spatial.transform import Rotation

    from policies.lm.generated_sequence import anchored_joint

    policy, obj, j, q0, _ = _grasp_setup(lm_data, lm_run)
    text = "Open it by 40 degrees."
    # the carry alone: the fingers and the end as decoded (test_finger_hold, test_amount_end)
    kept = policy.propose(text, obj, n=2, seed=3, joint=j, keep_fingers=False, keep_end=False)
    free = policy.propose(text, obj, n=2, seed=3, joint=j, follow=False)
    part = obj.joints[j].part

    def in_part(r, t, qq):  # the wrist's pose in the part's frame
        w = np.eye(4)
        w[:3, :3], w[:3, 3] = Rotation.from_rotvec(r).as_matrix(), t
        return np.linalg.inv(obj.part_pose(part, qq)) @ w

    for a, b in zip(kept, free, strict=True):
        # The same draw: tokens and fingers; the joint anchored to the start, the wrist carried.
        assert torch.equal(a.tokens, b.tokens)
        np.testing.assert_array_equal(a.arrays["hand_pose"], b.arrays["hand_pose"])
        kq, fq = a.arrays["object_q"].astype(np.float64), b.arrays["object_q"].astype(np.float64)
        lo, hi = obj.joint_ranges[j]
        anchored = np.clip(anchored_joint(fq[:, j], kq[0, j]), lo, hi)
        np.testing.assert_allclose(kq[:, j], anchored, atol=1e-6)
        np.testing.assert_allclose(kq[-1], fq[-1], atol=1e-6)  # the decoded end: the amount
        frames = zip(a.arrays["hand_rot"], a.arrays["hand_trans"], kq, strict=True)
        rel = [in_part(r, t, qq) for r, t, qq in frames]
        np.testing.assert_allclose(np.stack(rel), np.repeat(rel[:1], len(rel), 0), atol=1e-4)
        # the place on the part is the decoded first frame's, at its decoded joint value
        decoded = in_part(b.arrays["hand_rot"][0], b.arrays["hand_trans"][0], fq[0])
        np.testing.assert_allclose(rel[0], decoded, atol=1e-4)
        # Keypoints and the simulator's joints follow the carried wrist.
        np.testing.assert_allclose(a.arrays["keypoints"][:, 0], a.arrays["hand_trans"], atol=1e-5)
        np.testing.assert_allclose(a.arrays["hand_qpos"][:, :3], a.arrays["hand_trans"], atol=1e-4)


def test_generated_demo_sources_greedy_and_sampled(lm_data, lm_run, tmp_path):
    """``write_generated``: one file per source with the demo keys; sampled decoding is seeded
    by the source index, so a second run writes the same sequences."""
    from policies.imitation.generated import source_index, write_generated
    from policies.lm.generate import DEFAULT_SAMPLING
    from robots.demos.generated import REQUIRED, GeneratedSource

    ds = HaoiLangDataset(lm_data, "train", categories=["laptop"])
    idx = [0, 1]
    greedy = write_generated(lm_run[0], lm_data, "train", "laptop", idx, str(tmp_path / "g"))
    a = write_generated(lm_run[0], lm_data, "train", "laptop", idx, str(tmp_path / "a"),
                        sampling=DEFAULT_SAMPLING)  # fmt: skip
    b = write_generated(lm_run[0], lm_data, "train", "laptop", idx, str(tmp_path / "b"),
                        sampling=DEFAULT_SAMPLING)  # fmt: skip
    assert [f.name for f in greedy] == ["laptop_000000.npz", "laptop_000001.npz"]
    src = GeneratedSource(tmp_path / "g", "laptop")
    assert len(src) == 2
    for i in idx:
        r, g = ds.raw(i), src.raw(i)
        assert set(REQUIRED) <= set(g)
        assert g["task"] == str(r["task"]) and g["instruction"] == str(r["instruction"])
        np.testing.assert_allclose(g["goal"], np.atleast_1d(r["goal"]))
        with np.load(a[i]) as za, np.load(b[i]) as zb:
            np.testing.assert_array_equal(za["hand_pose"], zb["hand_pose"])
    # A further attempt for a task: its own file beside the first, sampled with its own seed.
    (r1,) = write_generated(lm_run[0], lm_data, "train", "laptop", [1], str(tmp_path / "g"),
                            attempt=1)  # fmt: skip
    assert r1.name == "laptop_000001_r1.npz" and source_index(r1.name) == 1
    assert [source_index(f.name) for f in greedy] == idx
    with np.load(r1) as z1, np.load(greedy[1]) as z0, np.load(a[1]) as za:
        assert str(z1["instruction"]) == str(z0["instruction"])
        assert not np.array_equal(z1["hand_pose"], z0["hand_pose"])
        assert not np.array_equal(z1["hand_pose"], za["hand_pose"])
    assert len(GeneratedSource(tmp_path / "g", "laptop")) == 3
    ds.close()
    # A source whose grasp moved the part: the proposal starts where its motion starts.
    from test_tokenizer_fixtures import build_moved_start_dataset

    moved = build_moved_start_dataset(tmp_path / "moved", 0.2)
    (f,) = write_generated(lm_run[0], moved, "train", "laptop", [0], str(tmp_path / "m"))
    r = HaoiLangDataset(moved, "train").raw(0)
    with np.load(f) as z:
        np.testing.assert_allclose(z["start"], r["object_q"][0])
        assert abs(float(z["start"][0]) - float(r["start"][0])) == pytest.approx(0.2)
        np.testing.assert_allclose(z["object_q"][0], r["object_q"][0], atol=1e-6)
