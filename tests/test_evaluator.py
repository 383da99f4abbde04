"""The evaluator and the generation metrics: hand-computed metric cases, volumes, motion sets,
the contrastive evaluator's training and checkpoints, the rows, and ``haoi eval generation``."""

from __future__ import annotations

import json
import os
from dataclasses import replace

import numpy as np
import pytest
import torch
from test_lm_train import _cfg, lm_config
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from haoi_envs.errors import HaoiError
from policies.evaluator import (
    EvaluatorCheckpointError,
    EvaluatorConfig,
    EvaluatorInputError,
    EvaluatorTrainConfig,
    MotionSet,
    diversity_cosine,
    diversity_euclidean,
    fid,
    load_motions,
    mean_interval,
    mm_dist,
    multimodality,
    r_precision,
)
from policies.evaluator.checkpoint import check_dataset, load_evaluator
from policies.evaluator.geometry import interaction_volume_cm3, penetration_volume_cm3
from policies.evaluator.metrics import frechet_distance
from policies.evaluator.trainer import train_evaluator

TINY = EvaluatorConfig(
    feature_dim=16,
    hidden_dim=16,
    num_layers=1,
    num_heads=2,
    dropout=0.0,
    frame_stride=1,
    max_frames=8,
)


# ---------------------------------------------------------------- metrics, by hand
def test_fid_of_identical_sets_is_zero_and_of_shifted_ones_the_squared_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(400, 3))
    assert fid(a, a) == pytest.approx(0.0, abs=1e-8)
    shift = np.array([1.0, -2.0, 0.5])
    assert fid(a, a + shift) == pytest.approx(float((shift**2).sum()), rel=1e-6)
    # 1-D Gaussians N(0, 1) and N(0, 4): 1 + 4 - 2 sqrt(4) = 1
    assert frechet_distance([0.0], [[1.0]], [0.0], [[4.0]]) == pytest.approx(1.0)
    with pytest.raises(EvaluatorInputError, match="features"):
        fid(a[:1], a)


def test_diversity_forms_by_hand():
    same = np.ones((10, 4))
    assert diversity_cosine(same) == pytest.approx(0.0, abs=1e-12)
    assert diversity_euclidean(same, pairs=50) == pytest.approx(0.0)
    assert diversity_cosine(np.eye(4)) == pytest.approx(1.0)  # orthogonal: cosine distance 1
    opposite = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert diversity_cosine(opposite) == pytest.approx(2.0)
    two = np.array([[0.0, 0.0], [3.0, 4.0]])
    assert diversity_euclidean(two, pairs=20) == pytest.approx(5.0)  # distinct rows only


def test_multimodality_mmdist_and_interval_by_hand():
    groups = np.array([[[0.0, 0.0], [3.0, 4.0]], [[1.0, 1.0], [1.0, 2.0]]])  # 5 and 1
    assert multimodality(groups) == pytest.approx(3.0)
    tri = np.array([[[0.0], [1.0], [3.0]]])  # pairs 1, 3, 2
    assert multimodality(tri) == pytest.approx(2.0)
    with pytest.raises(EvaluatorInputError, match="K >= 2"):
        multimodality(groups[:, :1])
    assert mm_dist([[0.0, 0.0], [1.0, 1.0]], [[3.0, 4.0], [1.0, 1.0]]) == pytest.approx(2.5)
    m, h = mean_interval([1.0, 3.0])
    assert m == 2.0 and h == pytest.approx(1.96 * 1.0 / np.sqrt(2))


def test_r_precision_ranks_each_motion_among_its_pool():
    rng = np.random.default_rng(1)
    t = rng.normal(size=(64, 8))
    np.testing.assert_allclose(r_precision(t, t + 1e-3, pool=32), [1.0, 1.0, 1.0])
    # each motion is nearest to the NEXT text: its own text is never first
    r = r_precision(t, np.roll(t, -1, axis=0), pool=64)
    assert r[0] < 0.1 and (np.diff(r) >= 0).all()
    with pytest.raises(EvaluatorInputError, match="fewer than one R-precision pool of 32"):
        r_precision(t[:10], t[:10])


# ---------------------------------------------------------------- volumes
def test_interaction_volume_counts_object_voxels_near_the_hand_once():
    from haoi_envs.objects import make_object

    obj = make_object("box", 0)
    q = np.asarray(obj.joint_ranges)[:, :1].T  # (1, J) closed
    far = np.full((1, 50, 3), 5.0)
    assert interaction_volume_cm3(obj, far, q) == 0.0
    lo, hi = obj.mesh(q[0]).bounds
    top = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.002])
    touch = (top + np.random.default_rng(0).uniform(-0.01, 0.01, (50, 3)) * [1, 1, 0])[None]
    one = interaction_volume_cm3(obj, touch, q)
    assert 0.5 < one < 50.0  # a few cm^2 of lid, up to 1 cm deep
    twice = interaction_volume_cm3(obj, np.concatenate([touch, touch]), np.concatenate([q, q]))
    assert twice == pytest.approx(one)  # the same voxels at two frames count once
    assert penetration_volume_cm3(obj, far, q) == 0.0


# ---------------------------------------------------------------- motion sets
def _motions(S=4, K=5, cats=("laptop", "box")) -> MotionSet:
    rng = np.random.default_rng(0)
    return MotionSet(
        keypoints=rng.normal(size=(S, K, 21, 3)).astype(np.float32) * 0.05,
        joint_delta=rng.normal(size=(S, K)).astype(np.float32),
        revolute=np.array([True, False] * (S // 2)),
        category=[cats[i % len(cats)] for i in range(S)],
        instruction=[f"Open it by {10 * i} degrees." for i in range(S)],
        facts=np.zeros((S, 15), np.float32),
        object_keys=[(cats[i % len(cats)], 0, "") for i in range(S)],
        joint=np.zeros(S, np.int64),
        start=np.zeros((S, 1)),
    )


def test_motion_set_checks_shapes_and_names_categories():
    m = _motions()
    assert m.motion_features().shape == (4, 5, 65) and not m.has_hand
    assert m.take([2, 0]).instruction == [m.instruction[2], m.instruction[0]]
    with pytest.raises(EvaluatorInputError, match=r"keypoints.*\(4, K, 21, 3\)"):
        replace(m, keypoints=m.keypoints[..., :2])
    with pytest.raises(EvaluatorInputError, match=r"valid: .*laptop"):
        replace(m, category=["laptopp", "box", "laptop", "box"])
    r = m.replace(m.keypoints + 1, m.joint_delta * 0)
    assert r.instruction == m.instruction and np.allclose(r.keypoints, m.keypoints + 1)
    # a prismatic change is read in units of 10 cm
    f = m.motion_features()
    assert f[1, 0, 63] == pytest.approx(m.joint_delta[1, 0] / 0.1, rel=1e-5)


@pytest.fixture(scope="session")
def ev_data(tmp_path_factory):
    return build_fake_dataset(tmp_path_factory.mktemp("ev_data"))


def test_load_motions_resamples_every_sequence_to_one_length(ev_data):
    from haoi_envs.data import HaoiLangDataset

    m = load_motions(ev_data, "train", frame_stride=1, max_frames=8)
    ds = HaoiLangDataset(ev_data, "train")
    assert len(m) == len(ds) and m.has_hand
    lengths = {ds.raw(i)["keypoints"].shape[0] for i in range(len(ds))}
    assert m.num_frames == max(lengths) and len(lengths) > 1  # the fake data mixes lengths
    for i in range(len(ds)):
        d = ds.raw(i)
        np.testing.assert_allclose(m.keypoints[i, 0], d["keypoints"][0])
        np.testing.assert_allclose(m.keypoints[i, -1], d["keypoints"][-1])
        j = int(d["joint"])
        assert m.joint_delta[i, 0] == pytest.approx(0.0, abs=1e-6)
        assert m.joint_delta[i, -1] == pytest.approx(d["object_q"][-1, j] - d["start"][j], 1e-5)
    with pytest.raises(EvaluatorInputError, match=r"no manifest\.json"):
        from policies.evaluator.checkpoint import manifest_sha256

        manifest_sha256(os.path.dirname(ev_data))


# ---------------------------------------------------------------- the evaluator
def _train_cfg(data, out, **kw) -> EvaluatorTrainConfig:
    args = dict(
        data=data,
        out=str(out),
        steps=20,
        batch_size=8,
        lr=3e-3,
        val_every=10,
        device="cpu",
        progress=False,
    )
    args.update(kw)
    return EvaluatorTrainConfig(**args)


@pytest.fixture(scope="session")
def ev_run(ev_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("ev_run") / "ev"
    res = train_evaluator(_train_cfg(ev_data, out, steps=30), TINY)
    return str(out), res


def test_evaluator_learns_and_its_checkpoint_round_trips(ev_data, ev_run):
    from policies.evaluator.features import FeatureExtractor

    out, res = ev_run
    assert res.step == 30 and os.path.isfile(os.path.join(out, "loss_curves.png"))
    rows = [json.loads(x) for x in open(os.path.join(out, "scalars.jsonl"))]
    loss = [r["value"] for r in rows if r["tag"] == "train/infonce"]
    assert np.mean(loss[-5:]) < np.mean(loss[:5])  # it learns
    model, state = load_evaluator(out)
    assert model.config.dataset_manifest_sha256 and state["step"] == 30
    m = load_motions(ev_data, "test", 1, 8)
    f = FeatureExtractor(model).motion(m)
    t = FeatureExtractor(model).text(m)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), TINY.feature_scale, rtol=1e-5)
    assert f.shape == t.shape == (len(m), TINY.feature_dim)


def test_evaluator_resume_equals_an_uninterrupted_run(ev_data, tmp_path):
    cfg = replace(TINY, dropout=0.2)  # dropout draws must continue across the resume
    a = train_evaluator(_train_cfg(ev_data, tmp_path / "a", steps=20), cfg)
    train_evaluator(_train_cfg(ev_data, tmp_path / "b", steps=10), cfg)
    b = train_evaluator(_train_cfg(ev_data, tmp_path / "b", steps=20), None)
    ma, _ = load_evaluator(a.checkpoint)
    mb, _ = load_evaluator(b.checkpoint)
    for k, v in ma.state_dict().items():
        torch.testing.assert_close(v, mb.state_dict()[k], msg=k)
    with pytest.raises(EvaluatorCheckpointError, match="another EvaluatorConfig"):
        train_evaluator(_train_cfg(ev_data, tmp_path / "b", steps=30), replace(TINY, hidden_dim=8))


def test_evaluator_refuses_other_datasets_and_foreign_runs(ev_data, ev_run, tmp_path):
    out, _ = ev_run
    model, state = load_evaluator(out)
    check_dataset(model.config, ev_data, out)  # its own dataset passes
    other = replace(model.config, dataset_manifest_sha256="0" * 64)
    with pytest.raises(EvaluatorCheckpointError, match="--allow-other-dataset"):
        check_dataset(other, ev_data, out)
    with pytest.raises(EvaluatorCheckpointError, match="schema"):
        check_dataset(replace(model.config, schema_version=99), ev_data, out)
    with pytest.raises(EvaluatorCheckpointError, match="haoi train evaluator"):
        load_evaluator(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(EvaluatorInputError, match="not a directory"):
        train_evaluator(_train_cfg(ev_data, tmp_path / "file"))
    with pytest.raises(EvaluatorInputError, match="batch_size"):
        train_evaluator(_train_cfg(ev_data, tmp_path / "big", batch_size=10_000), TINY)


# ---------------------------------------------------------------- rows and the report
@pytest.fixture(scope="session")
def ev_lm_run(ev_data, tmp_path_factory):
    from policies.lm.trainer import train_lm
    from policies.tokenizer import Tokenizer

    root = tmp_path_factory.mktemp("ev_lm")
    Tokenizer.from_config(tiny_config(), seed=0).save(root / "tok")
    train_lm(_cfg(ev_data, root / "tok", root / "lm", steps=4, val_every=2), lm_config())
    return str(root / "lm")


def test_baseline_rows_keep_the_known_frames():
    from policies.evaluator.rows import HoldRow, LinearRow, scored_frames

    cfg = lm_config()
    m = _motions(S=4, K=8)
    m = replace(
        m,
        rot=np.zeros((4, 8, 3), np.float32),
        pose=np.zeros((4, 8, 45), np.float32),
        trans=m.keypoints[:, :, 0].copy(),
        shape=np.zeros((4, 10), np.float32),
    )
    for task in ("prediction", "interpolation"):
        frames = scored_frames(task, 8, cfg)
        known = np.setdiff1d(np.arange(8), frames)
        held = HoldRow(cfg)(task, m, 0).motions
        np.testing.assert_array_equal(held.keypoints[:, known], m.keypoints[:, known])
        last = frames[0] - 1
        np.testing.assert_array_equal(
            held.keypoints[:, frames], m.keypoints[:, [last] * len(frames)]
        )
    frames = scored_frames("interpolation", 8, cfg)
    lin = LinearRow(cfg)("interpolation", m, 0).motions
    a, b = frames[0] - 1, frames[-1] + 1
    mid = lin.keypoints[:, frames]
    w = (frames - a) / (b - a)
    expect = (1 - w)[None, :, None, None] * m.keypoints[:, a : a + 1] + w[None, :, None, None] * (
        m.keypoints[:, b : b + 1]
    )
    np.testing.assert_allclose(mid, expect, atol=1e-6)


def test_report_writes_both_tables_with_every_row(ev_data, ev_run, ev_lm_run, tmp_path):
    from policies.evaluator.report import ReportConfig, run_report

    cfg = ReportConfig(
        evaluator=ev_run[0],
        data=ev_data,
        out=str(tmp_path / "rep"),
        lm_runs=(("tiny", ev_lm_run),),
        replications=2,
        mmodality_texts=2,
        mmodality_samples=2,
        geometry_sequences=2,
        regressor_steps=5,
        r_precision_pool=4,
        physics_sequences=2,
        video_sequences=2,
        device="cpu",
        progress=False,
    )
    res = run_report(cfg)
    gen = res["tasks"]["generation"]
    assert set(gen) == {"Real", "tiny", "Retrieval", "Regressor"}
    assert set(res["tasks"]["interpolation"]) == {
        "Real",
        "tiny",
        "Retrieval",
        "Hold last frame",
        "Linear fill",
    }
    for key in (
        "fid",
        "diversity",
        "diversity_euclidean",
        "mmdist",
        "r_precision_top3",
        "ade_mm",
        "fde_mm",
        "mmodality",
        "cuc",
        "iv_cm3",
        "penetration_cm3",
        "physics_success",
    ):
        assert np.isfinite(gen["tiny"][key]["mean"]), key
    assert (
        gen["Real"]["physics_success"]["n"] == 2
        and 0 <= gen["tiny"]["physics_success"]["mean"] <= 1
    )
    assert gen["tiny"]["fid"]["n"] == 2 and 0 < gen["tiny"]["cuc"]["mean"] <= 1
    assert "ade_mm" not in gen["Real"] and gen["Real"]["fid"]["mean"] >= 0
    table = open(tmp_path / "rep" / "table.md").read()
    assert "Table 1: generation" in table and "Table 2: prediction | interpolation" in table
    assert "| tiny |" in table and "| Linear fill |" in table
    assert os.path.getsize(tmp_path / "rep" / "comparison.png") > 1000
    import imageio.v3 as iio

    video = iio.imread(
        tmp_path / "rep" / "samples.mp4"
    )  # 2 test sequences x (Real, tiny, Retrieval, Regressor)
    assert video.shape[1] == 2 * 180 and video.shape[2] == 4 * 240
    again = run_report(
        replace(
            cfg,
            out=str(tmp_path / "rep2"),
            tasks=("generation",),
            video_sequences=0,
            lm_variants=("default", "raw", "greedy"),
        )
    )
    g2 = again["tasks"]["generation"]
    # Same seed, same draws (float sums may differ in the last digits between processes' states)
    assert g2["tiny"]["fid"]["mean"] == pytest.approx(gen["tiny"]["fid"]["mean"], rel=1e-5)
    assert g2["tiny"]["mmdist"]["mean"] == pytest.approx(gen["tiny"]["mmdist"]["mean"], rel=1e-5)
    # Decoded with the grammar alone and the wrist as decoded: a row of its own.
    assert g2["tiny, raw"]["ade_mm"]["mean"] != g2["tiny"]["ade_mm"]["mean"]
    # Greedy ids are the same in every replication and for every sample of one instruction.
    assert g2["tiny, greedy"]["mmodality"]["mean"] == pytest.approx(0.0, abs=1e-9)
    assert g2["tiny, greedy"]["fid"]["mean"] != g2["tiny"]["fid"]["mean"]
    with pytest.raises(HaoiError, match="wrist as decoded"):
        replace(cfg, lm_variants=("sideways",))
    with pytest.raises(EvaluatorInputError, match="R-precision pool of 1000"):
        run_report(replace(cfg, r_precision_pool=1000, out=str(tmp_path / "rep3")))


def test_cli_trains_an_evaluator_and_refuses_bad_rows(ev_data, tmp_path, capsys):
    from haoi_envs.cli.main import main

    assert (
        main(
            [
                "train",
                "evaluator",
                "--data",
                ev_data,
                "--out",
                str(tmp_path / "e"),
                "--steps",
                "2",
                "--batch-size",
                "4",
                "--val-every",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["step"] == 2
    with pytest.raises(SystemExit):
        main(
            [
                "eval",
                "generation",
                "--evaluator",
                "x",
                "--data",
                ev_data,
                "--out",
                "r",
                "--lm",
                "=run",
            ]
        )


def test_eval_generation_keeps_an_existing_report(ev_data, tmp_path, capsys):
    from haoi_envs.cli.main import main

    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "results.json").write_text("{}")
    code = main(
        [
            "eval",
            "generation",
            "--evaluator",
            str(tmp_path / "none"),
            "--data",
            ev_data,
            "--out",
            str(rep),
        ]
    )
    assert code != 0 and "--overwrite" in capsys.readouterr().err
    assert (rep / "results.json").read_text() == "{}"


def test_interaction_volume_follows_a_moving_part():
    from haoi_envs.objects import make_object

    obj = make_object("laptop", 0)
    lo, hi = obj.joint_ranges[0]
    k = obj.part_index(obj.joints[0].part)
    q0 = np.array([[lo + 0.5 * (hi - lo)]])
    pts = obj.sample_point_cloud(400, q=q0[0], seed=0)
    screen = pts.points[pts.part_id == k]
    far = np.linalg.norm(screen - obj.part_poses(q0[0])[k][:3, 3], axis=1)
    touch = screen[np.argsort(far)[-40:]]  # on the screen's top edge, far from the base
    one = interaction_volume_cm3(obj, touch[None], q0)
    assert one > 0
    # the same contact carried rigidly by the screen over 6 frames of its opening: counted once
    qs = np.linspace(lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo), 6)[:, None]
    p0 = obj.part_poses(q0[0])[k]
    frames = []
    for qt in qs:
        p = obj.part_poses(qt)[k]
        rel = (touch - p0[:3, 3]) @ p0[:3, :3]
        frames.append(rel @ p[:3, :3].T + p[:3, 3])
    moved = interaction_volume_cm3(obj, np.stack(frames), qs)
    assert moved == pytest.approx(one, rel=0.02)
