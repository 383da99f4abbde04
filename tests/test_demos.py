"""robots.demos: retargeted sequences tracked in the ShadowHand env, kept when the object
followed, stored as Minari datasets (haoi_envs.demo_format)."""

from __future__ import annotations

import dataclasses
import json
import math

import gymnasium as gym
import minari
import numpy as np
import pytest
from imitation_data import tiny_demos

import haoi_envs  # noqa: F401
from haoi_envs import demo_format as fmt
from haoi_envs.cli.main import main
from haoi_envs.data.dataset import HaoiLangDataset
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from robots.demos import DemoBuildConfig, build_demos, track_sequence
from robots.demos.builder import part_path
from robots.demos.expert import OVERSHOOT_SPAN, OVERSHOOT_STEPS, resample


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return tiny_demos(tmp_path_factory)


def test_shadow_wrist_rotation_targets_are_not_frozen():
    """The wrist hinges' targets span one turn either way (they were clipped to [0, 0])."""
    env = gym.make("haoi_envs/Laptop-Shadow-v0")
    u = env.unwrapped
    assert np.allclose(u.scene.ctrl_range[3:6], [[-2 * math.pi, 2 * math.pi]] * 3)
    env.reset(seed=0)
    before = u.wrist_target
    a = np.zeros(26, np.float32)
    a[3] = 1.0
    env.step(a)
    assert u.wrist_target[3] == pytest.approx(before[3] + 0.05)
    env.close()


def test_resample_one_frame_per_env_step():
    q = np.arange(5.0)[:, None] * np.ones((1, 3))  # 5 frames 0.02 s apart: 0.08 s
    out = resample(q, 0.02, 0.04)
    assert out.shape == (3, 3)
    assert np.allclose(out[:, 0], [0.0, 2.0, 4.0])
    with pytest.raises(InvalidArgumentError, match="positive"):
        resample(q, 0.0, 0.04)


def test_config_errors_name_the_choices():
    with pytest.raises(InvalidChoiceError, match="laptop"):
        DemoBuildConfig(data="d", out="o", categories=("laptops",))
    with pytest.raises(InvalidChoiceError, match="test"):
        DemoBuildConfig(data="d", out="o", split="testing")
    with pytest.raises(InvalidArgumentError, match="limit"):
        DemoBuildConfig(data="d", out="o", limit=0)


def test_build_writes_a_minari_dataset_of_kept_demos(built):
    _, demos = built
    path = fmt.dataset_dir(demos, "train", "laptop")
    ds = minari.MinariDataset(path)
    meta = ds.storage.metadata
    fmt.check_metadata(meta, "demos")
    assert meta[fmt.ENV_ID_KEY] == "haoi_envs/Laptop-Shadow-v0"
    assert meta[fmt.OBS_SIZE_KEY] == 141 and meta[fmt.ACTION_SIZE_KEY] == 26
    specs = fmt.read_episode_specs(demos, "train", "laptop")
    assert len(specs) == 2 and ds.total_episodes == sum(s.kept for s in specs) >= 1
    ep = ds[0]
    T = len(ep.actions)
    assert ep.observations.shape == (T + 1, 141) and ep.actions.shape == (T, 26)
    assert np.abs(ep.actions).max() <= 1.0
    assert ep.terminations[-1] and not ep.terminations[:-1].any() and not ep.truncations.any()
    m = next(iter(ds.storage.get_episode_metadata([0])))
    spec = fmt.EpisodeSpec.from_json(str(m[fmt.SPEC_KEY]))
    assert spec.kept and spec.split == "train" and spec.instruction
    assert m[fmt.REFERENCE_KEY].shape[1] == 26 and T <= spec.max_steps
    # The stored episode is reproducible from its spec: same start, same outcome.
    env = fmt.make_env(spec)
    obs, _ = fmt.reset_to(env, spec, seed=0)
    assert np.allclose(obs, ep.observations[0])
    for a in ep.actions:
        obs, _, term, _, info = env.step(a)
    assert term and info["success"]
    env.close()


def test_resume_skips_sequences_already_done(built):
    data, demos = built
    s = build_demos(DemoBuildConfig(data=str(data), out=str(demos), limit=2), progress=False)
    assert s.processed == {"laptop": 0} and s.skipped == {"laptop": 2}
    assert s.total == {"laptop": 2}
    assert part_path(demos, "train", "laptop", 0).is_file()
    saved = json.loads((demos / "train" / "build_config.json").read_text())
    assert DemoBuildConfig.from_dict(saved).limit == 2


def test_workers_after_torch_ran_give_the_same_demos(built, tmp_path):
    """Two workers after this process ran torch's threaded kernels (as the language model does
    before ``demos build --generated``) finish, with the single worker's demos (forked workers
    on one thread each: a forked child entering OpenMP with the parent's pool would hang)."""
    import torch

    torch.sin(torch.rand(1 << 16))  # starts the OpenMP thread pool in this process
    data, demos = built
    s = build_demos(DemoBuildConfig(data=str(data), out=str(tmp_path / "d"), limit=2, workers=2),
                    progress=False)  # fmt: skip
    assert s.processed == {"laptop": 2}
    one = fmt.read_episode_specs(demos, "train", "laptop")
    two = fmt.read_episode_specs(tmp_path / "d", "train", "laptop")
    assert [x.to_json() for x in two] == [x.to_json() for x in one]


def test_a_demo_is_kept_only_when_the_object_followed(built):
    data, _ = built
    ds = HaoiLangDataset(data, split="train", categories=["laptop"])
    rec = ds.raw(0)
    from robots.retarget.object_scene import ObjectRetargeters

    real = ObjectRetargeters().get("laptop", int(rec["instance"]), str(rec["variant"]), "keypoints")
    cfg = DemoBuildConfig(data=str(data), out="unused", hold_steps=5)
    good = track_sequence(rec, 0, "train", cfg, retargeter=real)
    assert good["spec"].kept and good["reason"] == ""

    class Frozen:  # the hand holds its first frame: the lid never moves
        def retarget_mano(self, *args):
            r = real.retarget_mano(*args)
            return type("R", (), {"qpos": np.repeat(r.qpos[:1], len(r.qpos), 0)})()

    bad = track_sequence(rec, 0, "train", cfg, retargeter=Frozen())
    assert not bad["spec"].kept and bad["reason"] == "goal_not_reached"
    assert bad["truncations"][-1] and not bad["terminations"].any()
    assert len(bad["actions"]) == bad["spec"].max_steps
    # The expert's overshoot carries the hand on with the lid after the last frame, by at most
    # half the task's motion by default: it can finish a motion, not make one.
    held = track_sequence(
        rec, 0, "train", dataclasses.replace(cfg, overshoot=0.0), retargeter=Frozen()
    )
    # The tail ramps in at the reference's own pace, over OVERSHOOT_STEPS steps at least.
    tail = max(OVERSHOOT_STEPS, math.ceil(OVERSHOOT_SPAN * len(held["reference"]) - 1e-9))
    assert len(bad["reference"]) == len(held["reference"]) + tail
    np.testing.assert_array_equal(bad["reference"][: len(held["reference"])], held["reference"])
    assert not held["spec"].kept
    whole = track_sequence(
        rec, 0, "train", dataclasses.replace(cfg, overshoot=1.2), retargeter=Frozen()
    )
    assert whole["spec"].kept  # a tail longer than the task's motion does the task by itself


def test_cli_prints_rate_and_kept_fraction(built, tmp_path, capsys):
    data, _ = built
    out = tmp_path / "d"
    code = main(["demos", "build", "--data", str(data), "--out", str(out), "--limit", "1",
                 "--refine", "2", "--quiet"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "sequences/min" in text and "kept demos/min" in text and "laptop" in text
    assert "of     1" in text
    line = fmt.episodes_file(out, "train", "laptop").read_text().splitlines()[0]
    assert json.loads(line)["env_id"] == "haoi_envs/Laptop-Shadow-v0"
    saved = json.loads((out / "train" / "build_config.json").read_text())
    assert saved["refine"] == 2


def test_spec_json_errors():
    with pytest.raises(fmt.DemoFormatError, match="not an episode spec"):
        fmt.EpisodeSpec.from_json('{"env_id": 1}')
    with pytest.raises(fmt.DemoFormatError, match="not a haoi demos dataset"):
        fmt.check_metadata({"dataset_id": "x"}, "somewhere")
    with pytest.raises(fmt.DemoFormatError, match="version"):
        fmt.check_metadata({fmt.FORMAT_KEY: fmt.FORMAT_NAME, fmt.VERSION_KEY: 99}, "x")


def test_generated_sequences_are_a_demo_source(built, tmp_path, capsys):
    """A directory of sequence files (haoi generate's format plus task, start and goal) builds
    demos like the dataset does; a file without the task facts is named in the error."""
    data, _ = built
    rec = HaoiLangDataset(data, split="train", categories=["laptop"]).raw(0)
    gen = tmp_path / "gen"
    gen.mkdir()
    from robots.demos.generated import REQUIRED as keys

    np.savez(gen / "laptop_000000.npz", **{k: np.asarray(rec[k]) for k in keys})
    out = tmp_path / "demos"
    s = build_demos(DemoBuildConfig(data="", out=str(out), generated=str(gen)), progress=False)
    assert s.total == {"laptop": 1} and s.kept == {"laptop": 1}
    (spec,) = fmt.read_episode_specs(out, "train", "laptop")
    assert spec.extra["source_file"] == "laptop_000000.npz" and spec.kept
    np.savez(gen / "laptop_000001.npz", **{k: np.asarray(rec[k]) for k in keys[:-3]})
    with pytest.raises(InvalidArgumentError, match="lacks task, start, goal"):
        build_demos(DemoBuildConfig(data="", out=str(out), generated=str(gen)), progress=False)
    assert main(["demos", "build", "--out", str(out)]) == 2
    assert "exactly one source" in capsys.readouterr().err


def test_the_builder_retargets_in_its_mode(built):
    data, _ = built
    rec = HaoiLangDataset(data, split="train", categories=["laptop"]).raw(0)
    base = DemoBuildConfig(data=str(data), out="unused", hold_steps=5)
    assert base.retarget_mode == "object"
    obj = track_sequence(rec, 0, "train", base)
    plain = track_sequence(rec, 0, "train", dataclasses.replace(base, retarget_mode="keypoints"))
    assert json.loads(obj["result"].config_json)["mode"] == "object"
    assert json.loads(plain["result"].config_json)["mode"] == "keypoints"
    assert not np.allclose(obj["result"].qpos, plain["result"].qpos)
    with pytest.raises(InvalidChoiceError, match="keypoints"):
        DemoBuildConfig(data=str(data), out="unused", retarget_mode="objects")


def test_dart_noise_moves_the_rollout_and_the_labels_stay_the_experts(built):
    data, _ = built
    rec = HaoiLangDataset(data, split="train", categories=["laptop"]).raw(0)
    base = DemoBuildConfig(data=str(data), out="unused", hold_steps=5)
    clean = track_sequence(rec, 0, "train", base)
    cfg = dataclasses.replace(base, noise=0.3)
    noisy = track_sequence(rec, 0, "train", cfg)
    again = track_sequence(rec, 0, "train", cfg)
    np.testing.assert_array_equal(noisy["observations"], again["observations"])  # seeded
    n = min(len(clean["observations"]), len(noisy["observations"]))
    assert not np.allclose(clean["observations"][:n], noisy["observations"][:n])
    # Replayed with the same noise, every stored action is the expert's at the visited state.
    env = fmt.make_env(noisy["spec"])
    try:
        u = env.unwrapped
        obs, _ = fmt.reset_to(env, noisy["spec"], seed=0)
        rng = np.random.default_rng(0)
        ref = noisy["reference"]
        for t, stored in enumerate(noisy["actions"]):
            np.testing.assert_allclose(obs, noisy["observations"][t], atol=1e-9)
            a = u.tracking_action(ref[min(t, len(ref) - 1)])
            np.testing.assert_allclose(stored, a, atol=1e-6)
            run = np.clip(a + 0.3 * rng.standard_normal(a.shape), -1.0, 1.0)
            obs, *_ = env.step(run)
    finally:
        env.close()
    with pytest.raises(InvalidArgumentError, match="noise"):
        dataclasses.replace(base, noise=-0.1)


def test_dart_demos_say_so_in_their_minari_metadata(built, tmp_path):
    data, demos = built
    out = tmp_path / "dart"
    build_demos(DemoBuildConfig(data=str(data), out=str(out), limit=2, noise=0.05), progress=False)
    meta = minari.MinariDataset(fmt.dataset_dir(out, "train", "laptop")).storage.metadata
    assert "DART" in meta["algorithm_name"] and "std 0.05" in meta["description"]
    assert json.loads(meta["haoi_build_config"])["noise"] == 0.05
    plain = minari.MinariDataset(fmt.dataset_dir(demos, "train", "laptop")).storage.metadata
    assert "DART" not in plain["algorithm_name"] + plain["description"]


def _frozen_first(asked: list, refuse: int | None = None):
    """An ``ObjectRetargeters`` whose build's own settings freeze the hand at its first frame
    (the lid never moves) and whose refinements retarget as usual, the ``refuse``-th
    refinement (1-based) refused; ``asked`` collects the overrides asked for."""
    from robots.retarget.errors import RetargetInputError
    from robots.retarget.object_scene import ObjectRetargeters

    real = ObjectRetargeters()

    class FrozenFirst(ObjectRetargeters):
        def get(self, category, instance, variant, mode, overrides=()):
            asked.append(tuple(overrides))
            rt = real.get(category, instance, variant, mode, overrides)
            if overrides and len(asked) - 1 != refuse:
                return rt

            class Frozen:
                def retarget_mano(self, *args, **kwargs):
                    if overrides:
                        raise RetargetInputError("refused")
                    r = rt.retarget_mano(*args, **kwargs)
                    return dataclasses.replace(r, qpos=np.repeat(r.qpos[:1], len(r.qpos), 0))

            return Frozen()

    return FrozenFirst()


def test_refinements_are_tried_in_turn_until_the_object_follows(built):
    from robots.demos.builder import track_refined
    from robots.demos.config import DEFAULT_REFINE
    from robots.demos.refinement import REFINEMENTS, refinements_for
    from robots.retarget.config import RetargetConfig

    assert DEFAULT_REFINE == len(REFINEMENTS)  # the builder tries them all by default
    assert len({r.name for r in REFINEMENTS}) == len(REFINEMENTS)
    assert refinements_for("keypoints", 4) == (None,)  # no contact settings to change
    assert refinements_for("object", 2) == (None, *REFINEMENTS[:2])
    assert refinements_for("object", 0) == (None,)
    for refinement in REFINEMENTS:  # every entry changes valid settings
        cfg = RetargetConfig().replace(**dict(refinement.overrides))
        for name, value in refinement.overrides:
            assert getattr(cfg, name) == value and getattr(RetargetConfig(), name) != value
    data, _ = built
    rec = HaoiLangDataset(data, split="train", categories=["laptop"]).raw(0)
    asked: list[tuple] = []
    base = DemoBuildConfig(data=str(data), out="unused", hold_steps=5, overshoot=0.0)
    made: list = []

    def on_attempt():
        made.append(lambda env: None)
        return made[-1]

    ep = track_refined(
        rec, 0, "train", base, retargeters=_frozen_first(asked), on_attempt=on_attempt
    )
    assert ep["spec"].kept and ep["spec"].extra["attempts"] == 2
    assert ep["spec"].extra["refinement"] == REFINEMENTS[0].name
    assert asked == [(), REFINEMENTS[0].overrides]
    assert ep["retarget_ms_per_frame"] > ep["result"].ms_per_frame  # both attempts counted
    assert len(made) == 2 and ep["on_step"] is made[1]
    # A refinement refused is skipped: the next one is tracked, not counted as an attempt.
    asked.clear()
    made.clear()
    ep = track_refined(
        rec, 0, "train", base, retargeters=_frozen_first(asked, refuse=1), on_attempt=on_attempt
    )
    assert asked == [(), REFINEMENTS[0].overrides, REFINEMENTS[1].overrides]
    assert ep["spec"].kept and ep["spec"].extra["attempts"] == 2 and ep["on_step"] is made[2]
    assert ep["spec"].extra["refinement"] == REFINEMENTS[1].name
    asked.clear()
    lost = track_refined(
        rec, 0, "train", dataclasses.replace(base, refine=0), retargeters=_frozen_first(asked)
    )
    assert not lost["spec"].kept and lost["spec"].extra["attempts"] == 1
    assert "refinement" not in lost["spec"].extra and asked == [()]
    with pytest.raises(InvalidArgumentError, match="refine"):
        dataclasses.replace(base, refine=len(REFINEMENTS) + 1)


def test_a_build_counts_its_refined_demos_and_resumes_only_with_the_same_refine(
    built, tmp_path, monkeypatch
):
    import robots.demos.builder as builder
    from robots.demos.refinement import REFINEMENTS

    data, _ = built
    monkeypatch.setattr(builder, "_RETARGETERS", _frozen_first([]))
    cfg = DemoBuildConfig(data=str(data), out=str(tmp_path / "d"), limit=1, hold_steps=5)
    summary = build_demos(cfg, progress=False)
    assert summary.kept == {"laptop": 1} and summary.refined == {"laptop": 1}
    assert "1 refined" in "\n".join(summary.lines())
    (spec,) = fmt.read_episode_specs(cfg.out, "train", "laptop")
    assert spec.extra["refinement"] == REFINEMENTS[0].name and spec.extra["attempts"] == 2
    with pytest.raises(fmt.DemoFormatError, match="--refine 4"):
        build_demos(dataclasses.replace(cfg, refine=0), progress=False)
    # A root from before the refinement (no refine saved) resumes with --refine 0 only.
    path = tmp_path / "d" / "train" / "build_config.json"
    saved = json.loads(path.read_text())
    del saved["refine"]
    path.write_text(json.dumps(saved))
    with pytest.raises(fmt.DemoFormatError, match="built with 0 refinements, not 4"):
        build_demos(cfg, progress=False)
    assert build_demos(dataclasses.replace(cfg, refine=0), progress=False).skipped == {"laptop": 1}


def test_a_long_reference_is_stored_in_blocks_and_read_back(tmp_path):
    """An HDF5 attribute must stay under 64 KiB: a long episode's (R, 26) reference goes into
    row blocks, which Minari's metadata reader gives back as a dict, and is read back whole."""
    import h5py
    from minari.dataset._storages.hdf5_storage import unflatten_dict

    short = np.arange(26 * 10, dtype=np.float64).reshape(10, 26)
    assert list(fmt.reference_metadata(short)) == [fmt.REFERENCE_KEY]
    long = np.random.default_rng(0).normal(size=(1000, 26))  # 208 kB, a 33 s episode
    entries = fmt.reference_metadata(long)
    assert len(entries) > 1 and all(v.nbytes <= fmt.REFERENCE_BLOCK_BYTES for v in entries.values())
    with h5py.File(tmp_path / "d.hdf5", "w") as f:
        g = f.create_group("episode_0")
        with pytest.raises(Exception, match="too large"):  # one attribute: what the bug was
            g.attrs.update({fmt.REFERENCE_KEY: long})
    with h5py.File(tmp_path / "d.hdf5", "a") as f:
        f["episode_0"].attrs.update(entries)
    with h5py.File(tmp_path / "d.hdf5", "r") as f:
        meta = unflatten_dict(dict(f["episode_0"].attrs))
    np.testing.assert_array_equal(fmt.read_reference(meta[fmt.REFERENCE_KEY]), long)
    np.testing.assert_array_equal(fmt.read_reference(short), short)  # the one-array form
