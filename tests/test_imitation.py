"""policies.imitation: BC and DAgger on haoi demos, checkpoints, evaluation, bad input."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import torch
from imitation_data import tiny_demos
from stable_baselines3 import PPO

from haoi_envs import demo_format as fmt
from haoi_envs.cli.main import main
from haoi_envs.errors import HaoiError, InvalidChoiceError
from policies.imitation import (
    ImitationConfig,
    ImitationError,
    evaluate,
    load_policy,
    train,
    wilson,
)
from policies.imitation.demos import load_demos
from policies.imitation.rollout import policy_action, run_episode
from policies.imitation.trainer import RESUME_FILE


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return tiny_demos(tmp_path_factory)[1]


@pytest.fixture(scope="module")
def bc_run(demos, tmp_path_factory):
    out = tmp_path_factory.mktemp("bc")
    cfg = ImitationConfig(demos=str(demos), out=str(out), epochs=5, max_steps=4, batch_size=32)
    return out, train(cfg, progress=False)


def test_wilson_interval():
    assert wilson(0, 0) == (0.0, 1.0)
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 20)[0] == 0.0 and wilson(20, 20)[1] == 1.0
    assert wilson(50, 100)[1] - wilson(50, 100)[0] < wilson(5, 10)[1] - wilson(5, 10)[0]


def test_config_round_trip_and_errors(tmp_path):
    cfg = ImitationConfig(demos="d", out=str(tmp_path), algo="dagger", net_arch=(8, 8))
    assert ImitationConfig.from_dict(json.loads(cfg.to_json())) == cfg
    with pytest.raises(InvalidChoiceError, match="'bc', 'dagger'"):
        ImitationConfig(demos="d", out="o", algo="ppo2")
    with pytest.raises(HaoiError, match="not an imitation run"):
        ImitationConfig.load(tmp_path)


def test_bc_writes_loadable_checkpoints(bc_run):
    out, summary = bc_run
    assert summary.gradient_steps == 4 and summary.rounds == 0 and summary.env_steps == 0
    saved = ImitationConfig.load(out)
    assert saved.algo == "bc" and saved.max_steps == 4
    policy, meta = load_policy(out)  # safetensors + JSON, no pickle
    assert meta["obs_size"] == 141 and meta["act_size"] == 26
    assert meta["env_ids"] == ["haoi_envs/Laptop-Shadow-v0"]
    ppo = PPO.load(out / "model.zip", device="cpu")
    obs = load_demos(meta["demos"])[0].observations[0]
    a_ppo, _ = ppo.predict(obs, deterministic=True)
    assert a_ppo.shape == (26,)
    assert np.allclose(np.clip(a_ppo, -1, 1), policy_action(policy, obs), atol=1e-5)
    # The extractor standardises with the demos' statistics (stored in the weights).
    assert not torch.allclose(policy.features_extractor.std, torch.ones(141))


def test_expert_relabels_the_stored_actions(demos):
    d = load_demos(demos)[0]
    roll = run_episode(None, d.spec, reference=d.reference)  # the expert drives and labels
    assert roll.success and roll.steps == len(d.actions)
    assert np.allclose(roll.expert_actions, d.actions, atol=1e-6)
    assert roll.observations.shape == (roll.steps, 141)


def test_dagger_aggregates_relabelled_states_and_resumes(demos, tmp_path):
    cfg = ImitationConfig(demos=str(demos), out=str(tmp_path), algo="dagger", epochs=1,
                          max_steps=2, dagger_rounds=1, dagger_episodes=1)  # fmt: skip
    s = train(cfg, progress=False)
    n_demo = sum(len(d.actions) for d in load_demos(demos))
    assert s.rounds == 1 and s.env_steps > 0 and s.samples == n_demo + s.env_steps
    assert len(s.rollout_success) == 1 and (tmp_path / RESUME_FILE).is_file()
    again = train(cfg, progress=False)  # everything done: resumes after round 1, no rollouts
    assert again.resumed_from == 1 and again.env_steps == 0 and again.gradient_steps == 0
    with pytest.raises(ImitationError, match="holds a 'dagger' run"):
        train(ImitationConfig(demos=str(demos), out=str(tmp_path), algo="bc"), progress=False)


def test_bad_demos_are_one_line_errors(demos, tmp_path):
    with pytest.raises(fmt.DemoFormatError, match="categories with 'train' demos: laptop"):
        load_demos(demos, categories=("box",))
    with pytest.raises(fmt.DemoFormatError, match="not a directory"):
        load_demos(tmp_path / "none")
    bad = tmp_path / "bad"
    shutil.copytree(demos, bad)
    meta_path = fmt.dataset_dir(bad, "train", "laptop") / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta[fmt.OBS_SIZE_KEY] = 140
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(fmt.DemoFormatError, match="another env version"):
        load_demos(bad)
    del meta[fmt.FORMAT_KEY]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(fmt.DemoFormatError, match="not a haoi demos dataset"):
        load_demos(bad)


def test_evaluate_and_cli(bc_run, demos, capsys):
    out, _ = bc_run
    policy, _ = load_policy(out)
    (r,) = evaluate(policy, demos, "train", ["laptop"], episodes=1)
    assert r.episodes == 1 and 0 <= r.successes <= 1 and r.expert_successes == 1
    assert r.instances == (0,) and r.env_steps > 0 and r.interval[0] <= r.rate <= r.interval[1]
    code = main(["eval-policy", "--run", str(out), "--split", "train", "--episodes", "2",
                 "--quiet"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "laptop" in text and "success" in text and "/2;" in text
    # the spelling, under the eval group: the same command and the same numbers
    assert main(["eval", "policy", "--run", str(out), "--split", "train", "--episodes", "2",
                 "--quiet"]) == 0  # fmt: skip

    def untimed(t):
        return re.sub(r"\d+ env steps/s", "", t)

    assert untimed(capsys.readouterr().out) == untimed(text)
    with pytest.raises(fmt.DemoFormatError, match="haoi demos build --split test"):
        evaluate(policy, demos, "test", ["laptop"], episodes=1)


def test_imitate_cli(demos, tmp_path, capsys):
    code = main(["imitate", "--demos", str(demos), "--algo", "bc", "--out", str(tmp_path / "r"),
                 "--epochs", "1", "--net-arch", "16", "--quiet"])  # fmt: skip
    assert code == 0
    assert "model.zip" in capsys.readouterr().out
    assert (tmp_path / "r" / "policy.safetensors").is_file()


@pytest.mark.parametrize("algo", ["bc+ppo", "ppo"])
def test_ppo_variants_train_for_the_step_budget(demos, tmp_path, algo):
    cfg = ImitationConfig(demos=str(demos), out=str(tmp_path), algo=algo, epochs=1, max_steps=2,
                          ppo_timesteps=64, n_envs=2, vec_env="dummy", ppo_n_steps=32,
                          net_arch=(16,))  # fmt: skip
    s = train(cfg, progress=False)
    assert s.env_steps == 64 and (s.gradient_steps > 0) == (algo == "bc+ppo")
    assert (tmp_path / "ppo_checkpoint.zip").is_file()
    policy, meta = load_policy(tmp_path)
    assert meta["algo"] == algo and PPO.load(tmp_path / "model.zip").policy is not None
    again = train(cfg, progress=False)  # the budget is spent: resumes with nothing left
    assert again.env_steps == 0


def test_spec_env_restarts_demo_episodes(demos):
    from policies.imitation.spec_env import SpecResetEnv

    ds = load_demos(demos)
    env = SpecResetEnv([d.spec for d in ds], seed=0)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (141,)
    assert any(np.allclose(obs, d.observations[0]) for d in ds)
    spec, steps = env._spec, 0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(26, np.float32))
        steps += 1
        if term or trunc:
            break
    assert term or (trunc and steps == spec.max_steps)
    env.close()


def test_generated_sources_are_resumed_without_the_model(demos, tmp_path):
    """Files already written are kept: the language model is not even loaded."""
    from policies.imitation.generated import write_generated

    data = demos.parent / "data"
    (tmp_path / "laptop_000000.npz").write_bytes(b"done")
    files = write_generated("no-such-run", str(data), "train", "laptop", [0], str(tmp_path))
    assert files == [tmp_path / "laptop_000000.npz"]
    assert (tmp_path / "laptop_000000.npz").read_bytes() == b"done"


def test_rollout_videos(bc_run, demos, tmp_path):
    from policies.imitation.video import record_episode

    policy, _ = load_policy(bc_run[0])
    spec = load_demos(demos)[0].spec
    path, success = record_episode(policy, spec, tmp_path / "v.mp4", size=64)
    assert path.stat().st_size > 0 and isinstance(success, bool)
    assert success == run_episode(policy, spec).success  # the same deterministic episode
    (r,) = evaluate(policy, demos, "train", ["laptop"], episodes=1, video_dir=tmp_path / "vid")
    name = "success" if r.successes else "failure"
    assert (tmp_path / "vid" / f"laptop_{name}.mp4").is_file()


def test_demo_term_decays_in_ppo(demos, tmp_path):
    """bc+ppo keeps the demos' BC loss in PPO's updates with a weight that decays per update."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from policies.imitation.checkpoint import policy_kwargs
    from policies.imitation.ppo import DemoAugmentedPPO
    from policies.imitation.spec_env import SpecResetEnv

    ds = load_demos(demos)
    venv = DummyVecEnv([lambda: SpecResetEnv([d.spec for d in ds])])
    # Logs under tmp_path: without a folder SB3 leaves an empty /tmp/SB3-* folder per run.
    model = DemoAugmentedPPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1,
                             policy_kwargs=policy_kwargs((16,), -1.0), device="cpu",
                             tensorboard_log=str(tmp_path / "tb"))  # fmt: skip
    obs = np.concatenate([d.observations[:-1] for d in ds])
    acts = np.concatenate([d.actions for d in ds])
    model.set_demos(obs, acts, weight=2.0, decay=0.5, steps=3)
    model.learn(64)  # two updates
    assert model.demo_weight == pytest.approx(0.5)
    venv.close()


def test_training_logs_tensorboard_and_resumes_without_unpickling(demos, tmp_path):
    import torch

    from policies.imitation.trainer import RESUME_FILE

    cfg = ImitationConfig(demos=str(demos), out=str(tmp_path / "run"), algo="bc", epochs=2,
                          batch_size=64, net_arch=(16,))  # fmt: skip
    train(cfg, progress=False)
    run = tmp_path / "run"
    assert list((run / "tb").glob("events.out.tfevents.*"))
    rows = [json.loads(x) for x in (run / "scalars.jsonl").read_text().splitlines()]
    assert {"train/mse", "train/neglogp"} <= {r["tag"] for r in rows}
    assert (run / "loss_curves.png").stat().st_size > 1000
    state = torch.load(run / RESUME_FILE, weights_only=True)  # no pickled objects in it
    assert state["gradient_steps"] > 0 and state["obs"].ndim == 2


def test_replay_films_the_policy_on_a_dataset_sequence(bc_run, tmp_path_factory, tmp_path, capsys):
    data = tiny_demos(tmp_path_factory)[0]
    run, _ = bc_run
    result = tmp_path / "r.npz"
    assert main(["retarget", str(data), "--index", "0", "--split", "train", str(result),
                 "--mode", "object"]) == 0  # fmt: skip
    video = tmp_path / "p.gif"
    argv = ["replay", str(result), str(video), "--data", str(data), "--index", "0", "--split",
            "train", "--size", "32"]  # fmt: skip
    assert main([*argv, "--policy", str(run)]) == 0
    out = capsys.readouterr().out
    assert "bc policy" in out and "steps, joint error" in out and video.is_file()
    for extra, message in (
        ([*argv, "--policy", str(run), "--expert", "--overwrite"], "give one"),
        (["replay", str(result), str(tmp_path / "q.gif"), "--policy", str(run)],
         "--policy runs a dataset sequence"),
        ([*argv, "--policy", str(tmp_path), "--overwrite"], "holds no trained policy"),
    ):  # fmt: skip
        assert main(extra) == 2
        assert message in capsys.readouterr().err


@pytest.fixture(scope="module")
def point_demos(tmp_path_factory):
    from imitation_data import tiny_point_demos

    return tiny_point_demos(tmp_path_factory)


@pytest.fixture(scope="module")
def point_bc_run(point_demos, tmp_path_factory):
    out = tmp_path_factory.mktemp("bc_points")
    cfg = ImitationConfig(demos=str(point_demos), out=str(out), epochs=5, max_steps=4,
                          batch_size=32, net_arch=(16,), point_net_arch=(16, 16))  # fmt: skip
    return out, train(cfg, progress=False)


def test_state_points_demos_store_dict_observations(point_demos, tmp_path_factory, capsys):
    import minari

    ds = load_demos(point_demos)
    assert len(ds) == 2
    for d in ds:
        obs, t = d.observations, len(d.actions)
        assert isinstance(obs, dict) and d.spec.env_kwargs["num_points"] == 32
        assert obs["state"].shape == (t + 1, 141) and obs["state"].dtype == np.float64
        assert obs["points"].shape == (t + 1, 32, 3) and obs["points"].dtype == np.float32
        assert obs["point_labels"].shape == (t + 1, 32, 2)
        assert set(np.unique(obs["point_labels"])) <= {0.0, 1.0}
    meta = minari.MinariDataset(fmt.dataset_dir(point_demos, "train", "laptop")).storage.metadata
    assert fmt.metadata_obs_mode(meta) == ("state+points", 32) and meta[fmt.OBS_SIZE_KEY] == 141
    # The first observation is the restarted episode's (the dict the env gives).
    env = fmt.make_env(ds[0].spec)
    first, _ = fmt.reset_to(env, ds[0].spec)
    env.close()
    assert np.allclose(first["points"], ds[0].observations["points"][0])
    # `demos build --obs-mode` on a root built in the other mode: a one-line error.
    data = tiny_demos(tmp_path_factory)[0]
    argv = ["demos", "build", "--data", str(data), "--out", str(point_demos), "--limit", "2"]
    assert main([*argv, "--obs-mode", "state", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "'state+points' (32 points), not 'state'" in err and "\n" not in err


def test_bc_on_state_points_demos(point_bc_run, point_demos):
    from stable_baselines3.common.policies import MultiInputActorCriticPolicy

    out, summary = point_bc_run
    assert summary.gradient_steps == 4
    policy, meta = load_policy(out)  # safetensors + JSON, no pickle
    assert isinstance(policy, MultiInputActorCriticPolicy)
    assert (meta["obs_mode"], meta["num_points"], meta["obs_size"]) == ("state+points", 32, 141)
    assert meta["point_net_arch"] == [16, 16]
    ppo = PPO.load(out / "model.zip", device="cpu")
    d = load_demos(point_demos)[0]
    for t in (0, len(d.actions) // 2):
        obs = {k: v[t] for k, v in d.observations.items()}
        a_ppo, _ = ppo.predict(obs, deterministic=True)
        assert np.allclose(np.clip(a_ppo, -1, 1), policy_action(policy, obs), atol=1e-5)
    assert not torch.allclose(policy.features_extractor.point_std, torch.ones(3))
    (r,) = evaluate(policy, point_demos, "train", ["laptop"], episodes=1)
    assert r.episodes == 1 and r.env_steps > 0


def test_dagger_on_state_points_demos(point_demos, tmp_path):
    cfg = ImitationConfig(demos=str(point_demos), out=str(tmp_path), algo="dagger", epochs=1,
                          max_steps=2, dagger_rounds=1, dagger_episodes=1, net_arch=(16,),
                          point_net_arch=(16,))  # fmt: skip
    s = train(cfg, progress=False)
    n_demo = sum(len(d.actions) for d in load_demos(point_demos))
    assert s.rounds == 1 and s.samples == n_demo + s.env_steps
    state = torch.load(tmp_path / RESUME_FILE, weights_only=True)
    assert state["obs"]["points"].shape == (s.samples, 32, 3)
    assert train(cfg, progress=False).resumed_from == 1  # the dict observations resume


@pytest.mark.parametrize("algo", ["bc+ppo", "ppo"])
def test_ppo_variants_on_state_points_demos(point_demos, tmp_path, algo):
    cfg = ImitationConfig(demos=str(point_demos), out=str(tmp_path), algo=algo, epochs=1,
                          max_steps=2, ppo_timesteps=64, n_envs=2, vec_env="dummy",
                          ppo_n_steps=32, net_arch=(16,), point_net_arch=(16,))  # fmt: skip
    assert train(cfg, progress=False).env_steps == 64
    _, meta = load_policy(tmp_path)
    assert meta["algo"] == algo and meta["obs_mode"] == "state+points"


def test_obs_mode_mismatch_is_one_line_error(bc_run, point_bc_run, demos, point_demos, capsys):
    from policies.imitation.replay_entry import run_policy_episode

    point_policy, _ = load_policy(point_bc_run[0])
    with pytest.raises(ImitationError, match=r"'state\+points' \(32 points\) .* 'state' ones"):
        evaluate(point_policy, demos, "train", ["laptop"], episodes=1)
    state_policy, _ = load_policy(bc_run[0])
    with pytest.raises(ImitationError, match=r"reads 'state' .* 'state\+points' \(32 points\)"):
        run_episode(state_policy, load_demos(point_demos)[0].spec)
    argv = ["eval-policy", "--run", str(point_bc_run[0]), "--demos", str(demos), "--split",
            "train", "--episodes", "1", "--quiet"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "'state+points' (32 points)" in err and "'state'" in err and "\n" not in err
    # replay --policy runs the policy in its run's mode, whatever the episode's spec says.
    r = run_policy_episode(point_bc_run[0], load_demos(demos)[0].spec)
    assert r["algo"] == "bc" and r["steps"] > 0


def test_imitate_cli_takes_the_mode_from_the_demos(point_demos, tmp_path, capsys):
    run = tmp_path / "r"
    assert main(["imitate", "--demos", str(point_demos), "--out", str(run), "--epochs", "1",
                 "--net-arch", "16", "--point-net-arch", "8", "--quiet"]) == 0  # fmt: skip
    _, meta = load_policy(run)
    assert meta["obs_mode"] == "state+points" and meta["point_net_arch"] == [8]
    assert main(["eval-policy", "--run", str(run), "--split", "train", "--episodes", "1",
                 "--quiet"]) == 0  # fmt: skip
    assert "/1;" in capsys.readouterr().out
