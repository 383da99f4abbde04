"""Training the tokenizer: learning, checkpoints, resume, determinism, CLI, errors, metrics."""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
from pathlib import Path

import pytest
import torch
from test_tokenizer_fixtures import build_fake_dataset, tiny_config

from haoi_envs.data import HaoiLangDataset, SchemaVersionError
from haoi_envs.errors import HaoiError, OutputPathError, RunInterruptedError
from policies.cli import register
from policies.tokenizer import (
    CheckpointError,
    FrameTable,
    Tokenizer,
    TokenizerConfig,
    TokenizerModel,
    TrainConfig,
    evaluate,
    load_checkpoint,
    train_tokenizer,
)
from policies.tokenizer.checkpoint import LATEST_FILE, META_FILE, MODEL_FILE
from policies.tokenizer.config import DEFAULT_SEARCH
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.trainer import (
    ObjectGroupedSampler,
    batch_indices,
    learning_rate,
)


@pytest.fixture(scope="session")
def data_root(tmp_path_factory):
    return build_fake_dataset(tmp_path_factory.mktemp("tok_train_data"))


def _cfg(data, out, **kw) -> TrainConfig:
    args = dict(data=data, out=str(out), steps=4, batch_size=16, lr=1e-3, val_every=2,
                val_frames=12, volume_frames=0, seed=3, device="cpu", progress=False)  # fmt: skip
    args.update(kw)
    return TrainConfig(**args)


def _weights(run) -> dict[str, torch.Tensor]:
    return load_checkpoint(run).model_state


def test_training_lowers_the_loss_on_a_fixed_batch(data_root):
    torch.manual_seed(0)
    m = TokenizerModel(tiny_config())
    table = FrameTable(HaoiLangDataset(data_root, "train"), 64)
    b = table.batch(torch.arange(32))
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        _, loss = m(b)
        opt.zero_grad()
        loss.total.backward()
        opt.step()
        losses.append(float(loss.terms["refine"].detach()))
    assert losses[-1] < 0.3 * losses[0]


def test_run_writes_checkpoints_logs_and_curves(data_root, tmp_path):
    res = train_tokenizer(_cfg(data_root, tmp_path / "run", volume_frames=2), tiny_config())
    run = tmp_path / "run"
    assert res.step == 4 and os.path.isdir(res.checkpoint)
    for f in (LATEST_FILE, "tokenizer_config.json", "train_config.json", "scalars.jsonl",
              "scalars.csv", "loss_curves.png"):  # fmt: skip
        assert (run / f).is_file(), f
    assert open(run / "loss_curves.png", "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    ck = load_checkpoint(run)
    assert ck.step == 4 and ck.config == tiny_config()
    assert sorted(os.listdir(run / "checkpoints")) == ["step-00000002", "step-00000004"]
    rows = [json.loads(x) for x in open(run / "scalars.jsonl")]
    tags = {r["tag"] for r in rows}
    assert {"train/total", "train/refine", "train/penetration", "val/mpjpe_mm"} <= tags
    assert sorted({r["step"] for r in rows if r["tag"] == "train/total"}) == [1, 2, 3, 4]
    # TensorBoard reads the same scalars.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    assert [e.step for e in acc.Scalars("train/total")] == [1, 2, 3, 4]
    assert "val/mpjpe_mm" in acc.Tags()["scalars"]
    m = res.metrics
    for k in ("mpjpe_mm", "vertex_error_mm", "joint_error", "penetration_depth_mm",
              "penetration_volume_cm3", "cuc_g", "perplexity_j"):  # fmt: skip
        assert k in m and m[k] >= 0, k
    assert 0 < m["cuc_g"] <= 1 and m["perplexity_g"] >= 1


def test_same_seed_same_weights_and_resume_matches_an_uninterrupted_run(data_root, tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    train_tokenizer(_cfg(data_root, a), tiny_config())
    train_tokenizer(_cfg(data_root, b), tiny_config())
    wa, wb = _weights(a), _weights(b)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    # Two steps, stop, then resume to four: the same weights as four straight steps.
    train_tokenizer(_cfg(data_root, c, steps=2), tiny_config())
    res = train_tokenizer(_cfg(data_root, c, steps=4), None)
    assert res.step == 4
    wc = _weights(c)
    assert all(torch.equal(wa[k], wc[k]) for k in wa)
    steps = [json.loads(x)["step"] for x in open(c / "scalars.jsonl")
             if json.loads(x)["tag"] == "train/total"]  # fmt: skip
    assert steps == [1, 2, 3, 4]
    # Another seed gives other weights.
    train_tokenizer(_cfg(data_root, tmp_path / "d", seed=4, steps=2), tiny_config())
    wd = _weights(tmp_path / "d")
    assert not all(torch.equal(wa[k], wd[k]) for k in wa)


def test_resume_refuses_another_config(data_root, tmp_path):
    train_tokenizer(_cfg(data_root, tmp_path, steps=2), tiny_config())
    with pytest.raises(CheckpointError, match="another TokenizerConfig"):
        train_tokenizer(_cfg(data_root, tmp_path, steps=3), tiny_config(codebook_size=64))


def test_batches_are_a_pure_function_of_the_step():
    a = batch_indices(7, 100, 16, seed=1)
    assert torch.equal(a, batch_indices(7, 100, 16, seed=1)) and len(a) == 16
    epoch = torch.cat([batch_indices(s, 100, 16, 1) for s in range(6)])
    assert len(set(epoch.tolist())) == 96  # one epoch: no frame twice


def test_grouped_batches_hold_few_objects_and_repeat_under_a_seed():
    object_index = torch.repeat_interleave(torch.arange(10), torch.arange(5, 15))
    s = ObjectGroupedSampler(object_index, batch_size=16, frames_per_object=4, seed=3)
    a = s.indices(11)
    assert torch.equal(a, ObjectGroupedSampler(object_index, 16, 4, 3).indices(11))
    assert not torch.equal(a, s.indices(12)) and len(a) == 16
    objs = object_index[a].view(4, 4)
    assert (objs == objs[:, :1]).all() and len(torch.unique(objs[:, 0])) == 4
    # Over many steps every frame is drawn and objects in proportion to their frames.
    seen = torch.cat([s.indices(k) for k in range(400)])
    assert len(torch.unique(seen)) == len(object_index)
    freq = torch.bincount(object_index[seen], minlength=10).double()
    assert freq[9] > freq[0]


def test_cosine_schedule_warms_up_then_decays(tmp_path):
    cfg = TrainConfig(data=tmp_path, out=tmp_path, steps=1000, lr=1e-3, warmup_steps=100)
    lrs = [learning_rate(k, cfg) for k in range(1000)]
    assert lrs[0] == pytest.approx(1e-5) and lrs[99] == pytest.approx(1e-3)
    assert all(a >= b for a, b in itertools.pairwise(lrs[100:]))
    assert lrs[-1] == pytest.approx(5e-5, rel=0.01)
    flat = TrainConfig(data=tmp_path, out=tmp_path, lr_schedule="constant")
    assert learning_rate(5, flat) == 1e-3
    with pytest.raises(HaoiError, match="lr_schedule"):
        TrainConfig(data=tmp_path, out=tmp_path, lr_schedule="cosin")
    with pytest.raises(HaoiError, match="frames_per_object"):
        TrainConfig(data=tmp_path, out=tmp_path, frames_per_object=-1)


def test_save_load_round_trip(data_root, tmp_path):
    ds = HaoiLangDataset(data_root, "val")
    tok = Tokenizer.from_config(tiny_config(variant="glr2j", ema=True), seed=2)
    path = tok.save(tmp_path)
    back = Tokenizer.load(tmp_path)
    assert back.config == tok.config
    sa, sb = tok.model.state_dict(), back.model.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert torch.equal(back.encode(ds[1], ds.object(1)), tok.encode(ds[1], ds.object(1)))
    assert Tokenizer.load(path).config == tok.config  # a checkpoint directory works too


def test_a_checkpoint_older_than_keypoint_input_loads_with_it_off(tmp_path):
    # Written before the field existed: a model without keypoint inputs, config without the key.
    tok = Tokenizer.from_config(tiny_config(keypoint_input=False))
    ck = tok.save(tmp_path / "run")
    cfg = json.loads((Path(ck) / "tokenizer_config.json").read_text())
    del cfg["keypoint_input"]
    (Path(ck) / "tokenizer_config.json").write_text(json.dumps(cfg))
    loaded = Tokenizer.load(tmp_path / "run")
    assert loaded.config.keypoint_input is False and TokenizerConfig().keypoint_input is True
    for a, b in zip(loaded.model.state_dict().values(), tok.model.state_dict().values(),
                    strict=True):  # fmt: skip
        assert torch.equal(a, b)


def test_damaged_and_foreign_checkpoints_are_refused(tmp_path):
    tok = Tokenizer.from_config(tiny_config())
    ck = tok.save(tmp_path / "run")
    with pytest.raises(CheckpointError, match="not a tokenizer run"):
        Tokenizer.load(tmp_path)
    with pytest.raises(CheckpointError, match="no such directory"):
        Tokenizer.load(tmp_path / "missing")
    # A config written by older code, without a field this code's model depends on.
    old = tmp_path / "old"
    shutil.copytree(ck, old)
    cfg = json.loads((old / "tokenizer_config.json").read_text())
    del cfg["articulated_frame"]
    (old / "tokenizer_config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"lacks \['articulated_frame'\].*retrain"):
        Tokenizer.load(old)
    # Damaged weights: the checksum no longer matches.
    bad = tmp_path / "bad"
    shutil.copytree(ck, bad)
    with open(bad / MODEL_FILE, "r+b") as f:
        f.seek(200)
        f.write(b"\x00\x01\x02\x03")
    with pytest.raises(CheckpointError, match="SHA-256"):
        Tokenizer.load(bad)
    # A foreign file (a pickle, not safetensors) even with a matching checksum is never run.
    foreign = tmp_path / "foreign"
    shutil.copytree(ck, foreign)
    import hashlib
    import pickle

    (foreign / MODEL_FILE).write_bytes(pickle.dumps({"x": 1}))
    meta = json.loads((foreign / META_FILE).read_text())
    meta["files"][MODEL_FILE] = hashlib.sha256((foreign / MODEL_FILE).read_bytes()).hexdigest()
    (foreign / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="safetensors"):
        Tokenizer.load(foreign)
    # Another format tag.
    meta["format"] = "something-else"
    (foreign / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="format"):
        Tokenizer.load(foreign)
    # Weights of another architecture.
    other = Tokenizer.from_config(tiny_config(codebook_dim=8)).save(tmp_path / "other")
    shutil.copy(
        os.path.join(ck, "tokenizer_config.json"), os.path.join(other, "tokenizer_config.json")
    )
    with pytest.raises(CheckpointError, match="shape"):
        Tokenizer.load(other)


def test_dataset_of_another_schema_version_is_refused(data_root, tmp_path):
    root = tmp_path / "old"
    shutil.copytree(data_root, root)
    m = json.loads((root / "manifest.json").read_text())
    m["schema_version"] = 999
    (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(SchemaVersionError, match="999"):
        train_tokenizer(_cfg(str(root), tmp_path / "run"), tiny_config())
    assert not (tmp_path / "run").exists()  # refused before the run directory was made


def test_cli_trains_through_register(data_root, tmp_path, capsys):
    p = argparse.ArgumentParser(prog="haoi")
    register(p.add_subparsers(dest="command"))
    out = tmp_path / "run"
    args = p.parse_args(["train", "tokenizer", "--data", data_root, "--out", str(out),
                         "--steps", "2", "--batch-size", "8", "--val-every", "2",
                         "--val-frames", "8", "--volume-frames", "0", "--codebook-size", "16",
                         "--codebook-dim", "8",
                         "--hidden-dim", "16", "--num-points", "32", "--variant", "glr",
                         "--ema", "--device", "cpu", "--quiet"])  # fmt: skip
    assert args.func(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["step"] == 2 and "mpjpe_mm" in printed["metrics"]
    assert 0 < printed["metrics"]["train_cuc_g"] <= 1 and "train_cuc_r1" in printed["metrics"]
    ck = load_checkpoint(out)
    assert ck.config.variant == "glr" and ck.config.ema and ck.config.codebook_size == 16
    with pytest.raises(SystemExit):
        p.parse_args(["train", "tokenizer", "--data", data_root])  # --out is required


def test_cli_evaluates_a_run_and_writes_the_reconstruction_video(data_root, tmp_path, capsys):
    from policies.cli import register_eval

    run = tmp_path / "run"
    train_tokenizer(_cfg(data_root, run, steps=2), tiny_config())
    p = argparse.ArgumentParser(prog="haoi")
    register_eval(p.add_subparsers(dest="command"))
    video = tmp_path / "recon.gif"
    base = ["eval", "tokenizer", "--run", str(run), "--data", data_root, "--volume-frames", "0"]
    args = p.parse_args([*base, "--video", str(video), "--device", "cpu"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "mpjpe_mm" in out and "cuc_g" in out and "MPJPE" in out
    import imageio.v3 as iio

    frames = iio.imread(video, index=None)
    val = HaoiLangDataset(data_root, "val")
    assert frames.shape[0] == val.record(0).num_frames and frames.shape[2] == 2 * 360
    args = p.parse_args([*base, "--video", str(video)])
    with pytest.raises(HaoiError, match="--overwrite"):  # the existing video is kept
        args.func(args)
    args = p.parse_args([*base, "--index", "99", "--video", str(tmp_path / "other.gif")])
    with pytest.raises(HaoiError, match="--index 99"):
        args.func(args)
    capsys.readouterr()
    near = p.parse_args([*base, "--search", "1", "--json"])
    assert near.func(near) == 0
    nearest = json.loads(capsys.readouterr().out)
    searched = p.parse_args([*base, "--json"])
    assert searched.search == DEFAULT_SEARCH and searched.func(searched) == 0
    assert json.loads(capsys.readouterr().out)["mpjpe_mm"] <= nearest["mpjpe_mm"] + 1e-6
    args = p.parse_args([*base, "--search", "0"])
    with pytest.raises(HaoiError, match="search"):
        args.func(args)


def test_reconstruction_of_a_sequence_matches_the_batched_metrics(data_root, tmp_path):
    from policies.tokenizer.reconstruction import decoded_record, reconstruct_sequence

    run = tmp_path / "run"
    train_tokenizer(_cfg(data_root, run, steps=2), tiny_config())
    tok = Tokenizer.load(run)
    val = HaoiLangDataset(data_root, "val")
    record, obj = val.record(0), val.object(0)
    rec = reconstruct_sequence(tok, record, obj)
    T = record.num_frames
    assert rec.tokens.shape == (T, 4) and rec.mpjpe_mm.shape == (T,)
    table = FrameTable(HaoiLangDataset(data_root, "val"), tok.config.num_points)
    b = table.batch(torch.arange(T))
    tokens = tok.model.encode(b, search=DEFAULT_SEARCH)
    assert torch.equal(rec.tokens, tokens)
    out = tok.model.decode(tokens, b.object_index, b.objects, b.shape, b.joint)
    gt = tok.model.hand(b.rot, b.pose, b.trans, b.shape).keypoints
    batched = 1000 * (out.keypoints - gt).norm(dim=-1).mean(-1)
    assert torch.allclose(torch.as_tensor(rec.mpjpe_mm), batched, atol=1e-3)
    nearest = reconstruct_sequence(tok, record, obj, search=1)
    assert float(nearest.mpjpe_mm.mean()) >= float(rec.mpjpe_mm.mean()) - 1e-3
    dec = decoded_record(record, obj, rec)
    assert dec.hand_qpos.shape == record.hand_qpos.shape and dec.caption == record.caption
    lo, hi = obj.joint_ranges[int(record.joint)]
    assert (dec.object_q[:, int(record.joint)] >= lo).all()


def test_evaluate_reports_every_codebook(data_root):
    torch.manual_seed(0)
    m = TokenizerModel(tiny_config(shared_codebook=True))
    val = FrameTable(HaoiLangDataset(data_root, "val"), 64)
    r = evaluate(m, val, batch_size=7, volume_frames=2)
    assert r["frames"] == len(val)
    assert "cuc_shared" in r and "cuc_g" not in r
    assert r["mpjpe_mm"] > 0 and r["penetration_frac"] <= 1


@pytest.mark.slow
def test_train_tokenizer_example_runs(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "train_tokenizer.py"
    res = subprocess.run([sys.executable, str(script), "--out", str(tmp_path), "--steps", "4"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    assert "tokens (20, 4)" in res.stdout and "MPJPE" in res.stdout


def test_a_run_refused_during_its_set_up_leaves_no_directory(data_root, tmp_path, monkeypatch):
    from policies.tokenizer import trainer

    def refuse(config):
        raise TokenizerInputError("hidden_dim", "refused for the test")

    monkeypatch.setattr(trainer, "build_model", refuse)
    with pytest.raises(TokenizerInputError, match="refused for the test"):
        train_tokenizer(_cfg(data_root, tmp_path / "new"), tiny_config())
    assert not (tmp_path / "new").exists()
    (tmp_path / "kept").mkdir()  # a directory that was there before is left alone
    with pytest.raises(TokenizerInputError):
        train_tokenizer(_cfg(data_root, tmp_path / "kept"), tiny_config())
    assert (tmp_path / "kept").is_dir()


def test_out_naming_a_file_is_a_one_line_error(data_root, tmp_path):
    plain = tmp_path / "plain"
    plain.write_text("x")
    with pytest.raises(TokenizerInputError, match="existing file, not a run directory"):
        train_tokenizer(_cfg(data_root, plain), tiny_config())
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        train_tokenizer(_cfg(data_root, plain / "run"), tiny_config())
    assert plain.read_text() == "x"


def test_ctrl_c_names_the_last_checkpoint_to_resume_from(data_root, tmp_path, monkeypatch):
    from policies.tokenizer import trainer
    from policies.tokenizer.scalar_log import ScalarLog

    real = trainer.learning_rate

    def interrupt_at(at):
        def lr(step, cfg):
            if step == at:
                raise KeyboardInterrupt
            return real(step, cfg)

        return lr

    monkeypatch.setattr(ScalarLog, "plot", lambda self, path=None: "")  # a slow picture
    run = tmp_path / "run"
    cfg = _cfg(data_root, run, steps=2, val_every=1, batch_size=4, val_frames=4)
    monkeypatch.setattr(trainer, "learning_rate", interrupt_at(0))
    with pytest.raises(RunInterruptedError, match="step 0 of 2, before the first checkpoint"):
        train_tokenizer(cfg, tiny_config())
    monkeypatch.setattr(trainer, "learning_rate", interrupt_at(1))
    with pytest.raises(RunInterruptedError) as info:
        train_tokenizer(cfg, tiny_config())
    msg = str(info.value)
    assert "stopped at step 1 of 2" in msg and "step-00000001' (step 1)" in msg
    assert f"resume from it with 'haoi train tokenizer --data {data_root} --out {run}" in msg
    assert info.value.exit_code == 130 and "\n" not in msg
    assert load_checkpoint(run).step == 1  # what the same command resumes from


def _two_checkpoints(run):
    tok = Tokenizer.from_config(tiny_config())
    return tok, tok.save(run, step=1), tok.save(run, step=2)


def test_without_latest_json_the_newest_intact_checkpoint_is_used(tmp_path):
    run = tmp_path / "run"
    _, first, second = _two_checkpoints(run)
    (run / LATEST_FILE).unlink()
    with pytest.warns(UserWarning, match="no latest.json: using its newest intact checkpoint"):
        assert load_checkpoint(run).step == 2
    with open(Path(second) / MODEL_FILE, "r+b") as f:  # the newest is damaged
        f.seek(100)
        f.write(b"\xff\xfe")
    with pytest.warns(UserWarning, match="step-00000001"):
        assert load_checkpoint(run).path == first
    os.remove(Path(first) / MODEL_FILE)
    with pytest.raises(CheckpointError, match="none of its 2 checkpoints verifies"):
        load_checkpoint(run)


def test_a_killed_save_leaves_nothing_stale(tmp_path):
    run = tmp_path / "run"
    tok, _, _ = _two_checkpoints(run)
    root = run / "checkpoints"
    old, fresh = root / ".tmp-step-00000003-killed", root / ".tmp-step-00000003-saving"
    for d in (old, fresh):
        d.mkdir()
        (d / MODEL_FILE).write_bytes(b"half a file")
    os.utime(old, (0, 0))
    (run / f"{LATEST_FILE}.tmp-12345").write_text("{")
    load_checkpoint(run)  # a load removes the stale one; a young one may be a save in progress
    assert not old.exists() and fresh.exists()
    tok.save(run, step=3)  # the run's writer removes every temporary left
    assert sorted(p.name for p in root.iterdir()) == ["step-00000002", "step-00000003"]
    assert not list(run.glob("*.tmp-*"))


def test_checkpoints_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        ck = Tokenizer.from_config(tiny_config()).save(tmp_path / "run")
    finally:
        os.umask(old)
    assert os.stat(ck).st_mode & 0o777 == 0o755
    assert os.stat(Path(ck) / MODEL_FILE).st_mode & 0o777 == 0o644
