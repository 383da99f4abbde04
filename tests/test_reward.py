"""The reward and success of the manipulation task, and a recorded-trajectory determinism check."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from env_trajectories import FIXTURE, approach_action, cases

from haoi_envs.envs import scene_reader
from haoi_envs.envs.manipulation_env import ManipulationEnv
from haoi_envs.envs.manipulation_task import (
    REWARD_PARTS,
    ManipulationTask,
    Measurement,
    RewardWeights,
    observation_layout,
)
from haoi_envs.envs.scene_reader import SceneReader
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError

CASES = cases()


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("case", sorted(CASES))
def test_trajectory_matches_the_recorded_fixture(case, recorded):
    """Rewards, observations, info and flags of a seeded rollout equal the recording's.

    The fixture was recorded before the reward moved into the task and the step was optimised.
    Floats are compared to 1e-9 relative (on the machine that recorded it they are bit-identical;
    another CPU's BLAS or MuJoCo kernels may differ in the last bits), everything else exactly.
    """
    got = CASES[case]()
    want = {k.split(":", 1)[1]: v for k, v in recorded.items() if k.split(":", 1)[0] == case}
    assert sorted(got) == sorted(want), "the recorded arrays differ"
    for k, w in want.items():
        g = np.asarray(got[k])
        assert g.shape == w.shape and g.dtype.kind == w.dtype.kind, k
        if w.dtype.kind == "f":
            np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-12, err_msg=f"{case}: {k}")
        else:
            np.testing.assert_array_equal(g, w, err_msg=f"{case}: {k}")


# ---------------------------------------------------------------------------- reward weights
LAPTOP = "haoi_envs/Laptop-MANO-v0"
CUSTOM = {"reach": 1.0, "contact": 0.0, "joint": 3.0, "success": 7.0, "ctrl": 0.1}


def _steps(env, seed: int, n: int = 10):
    """(obs, reward, info) of n approach steps after a seeded reset."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    out = []
    for _ in range(n):
        obs, r, _, _, info = env.step(approach_action(env, rng))
        out.append((obs, r, info))
    return out


def test_default_weights_are_the_documented_reward():
    w = RewardWeights()
    assert w.to_dict() == {"reach": 0.5, "contact": 0.5, "joint": 2.0, "success": 5.0,
                           "ctrl": 0.01, "reach_scale": 10.0, "contact_cap": 3}  # fmt: skip
    doc = " ".join((ManipulationEnv.__doc__ or "").split())
    assert "reward = 0.5 reach + 0.5 contact + 2 joint + 5 success + ctrl" in doc
    assert "reward_reach = 1 - tanh(10 d)" in doc
    assert "min(contacts with the moved part, 3) / 3" in doc and "-0.01 |a|^2" in doc
    for part in REWARD_PARTS:
        assert part in doc


def test_reward_weights_given_to_gym_make_change_only_the_weighted_sum():
    base = gym.make(LAPTOP)
    env = gym.make(LAPTOP, reward_weights=CUSTOM)
    w = env.unwrapped.task.weights
    assert w == RewardWeights(**CUSTOM) and env.unwrapped.reward_weights == w
    assert gym.make(LAPTOP, reward_weights=w).unwrapped.task.weights is w
    for (o0, r0, i0), (o1, r1, i1) in zip(_steps(base, 3), _steps(env, 3), strict=True):
        np.testing.assert_array_equal(o0, o1)
        assert {k: v for k, v in i0.items() if k != "reward_ctrl"} == {
            k: v for k, v in i1.items() if k != "reward_ctrl"
        }
        assert i1["reward_ctrl"] == pytest.approx(10.0 * i0["reward_ctrl"])
        parts = [i1[p] for p in REWARD_PARTS[:4]]
        want = np.dot([w.reach, w.contact, w.joint, w.success], parts) + i1["reward_ctrl"]
        assert r1 == pytest.approx(want, abs=1e-12)
        assert r0 == pytest.approx(
            0.5 * parts[0] + 0.5 * parts[1] + 2 * parts[2] + 5 * parts[3] + i0["reward_ctrl"],
            abs=1e-12,
        )


def test_reward_shapes_follow_their_fields():
    base = _steps(gym.make(LAPTOP), 4, 12)
    shaped = _steps(gym.make(LAPTOP, reward_weights={"reach_scale": 20.0, "contact_cap": 1}), 4, 12)
    for (_, _, i0), (_, _, i1) in zip(base, shaped, strict=True):
        d = np.arctanh(1.0 - i0["reward_reach"]) / 10.0  # metres, from the default term
        assert i1["reward_reach"] == pytest.approx(1.0 - np.tanh(20.0 * d), abs=1e-9)
        assert i1["reward_contact"] == min(i1["num_contacts"], 1)
        assert i0["reward_contact"] == min(i0["num_contacts"], 3) / 3
    assert any(i["num_contacts"] > 0 for _, _, i in shaped), "the rollout should touch the part"


def test_the_task_computes_reward_and_success_from_a_measurement():
    from haoi_envs.objects import make_object

    obj = make_object("laptop", 0)
    task = ManipulationTask.make(obj, weights={"ctrl": 0.0})
    s, g = float(task.start[0]), float(task.goal[0])
    half = task.get_reward(Measurement(s + 0.5 * (g - s), 6, 0.0), np.ones(27))
    assert half.parts == {"reward_reach": 1.0, "reward_contact": 1.0, "reward_joint": 0.5,
                          "reward_success": 0.0, "reward_ctrl": 0.0}  # fmt: skip
    assert half.reward == pytest.approx(0.5 + 0.5 + 2 * 0.5) and not half.success
    assert half.joint_error == pytest.approx(0.5 * abs(g - s))
    done = task.get_reward(Measurement(g, 0, 1e9), np.zeros(27))
    assert done.success and done.reward == pytest.approx(2.0 + 5.0) and done.joint_error == 0.0
    assert task.is_success(g) and not task.is_success(s)
    back = task.get_reward(Measurement(s - 10.0, 0, 1e9), np.zeros(27))
    assert back.parts["reward_joint"] == -1.0  # progress is clipped to [-1, 1]


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ({"reech": 1.0}, r"unknown reward weight\(s\) 'reech'; valid fields: reach, contact, "
         r"joint, success, ctrl, reach_scale, contact_cap; did you mean 'reach'\?"),
        ({"success": -1.0}, "success must be >= 0"),
        ({"ctrl": -0.01}, r"ctrl must be >= 0, got -0.01 \(ctrl is a cost"),
        ({"joint": float("nan")}, "joint must be a finite number"),
        ({"reach": True}, "reach must be a finite number, got True"),
        ({"contact": "1"}, "contact must be a finite number"),
        ({"reach_scale": 0.0}, r"reach_scale must be > 0 \(1/m\)"),
        ({"contact_cap": 0}, "contact_cap must be a positive integer"),
        ({"contact_cap": 2.5}, "contact_cap must be a positive integer"),
        ([1.0, 2.0], "reward_weights must be a RewardWeights, a dict of its fields"),
    ],
)  # fmt: skip
def test_bad_reward_weights_are_refused_by_gym_make(weights, match):
    with pytest.raises(InvalidArgumentError, match=match):
        gym.make(LAPTOP, reward_weights=weights)


def test_reward_weights_round_trip_and_pickle_with_the_env():
    w = RewardWeights(**CUSTOM, contact_cap=np.int64(2))
    assert RewardWeights.from_dict(w.to_dict()) == w and type(w.contact_cap) is int
    assert RewardWeights.coerce(None) == RewardWeights() and RewardWeights.coerce(w) is w
    env = gym.make(LAPTOP, reward_weights=w.to_dict()).unwrapped
    again = pickle.loads(pickle.dumps(env))
    assert again.task.weights == w
    a, b = _steps(env, 5, 4), _steps(again, 5, 4)
    assert [r for _, r, _ in a] == [r for _, r, _ in b]


def test_dm_env_view_rewards_with_the_weights():
    from haoi_envs.envs.dm_env_view import load

    view = load("laptop", seed=0, reward_weights=CUSTOM)
    view.reset()
    gym_env = gym.make(LAPTOP, reward_weights=CUSTOM).unwrapped
    gym_env.reset(seed=0)
    a = np.full(view.action_spec().shape, 0.2)
    for _ in range(3):
        ts = view.step(a)
        _, r, *_ = gym_env.step(a)
        assert ts.reward == pytest.approx(r, abs=1e-12)
    assert set(REWARD_PARTS) <= set(view.task.info)


# ---------------------------------------------------------------------------- observation layout
def _docstring_table(doc: str, header: str) -> list[list[str]]:
    lines = [ln.strip() for ln in doc.splitlines()]
    i = lines.index(header) + 2  # past the header and its |---| row
    rows = []
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([c.strip() for c in lines[i].strip("|").split("|")])
        i += 1
    return rows


@pytest.mark.parametrize("env_name", [LAPTOP, "haoi_envs/Eyeglasses-Shadow-v0"])
def test_observation_layout_is_the_docstring_table(env_name):
    env = gym.make(env_name).unwrapped
    nh, J = env.scene.num_hand_joints, env.obj.num_joints
    layout = observation_layout(nh, J)
    assert env.task.observation_layout(nh) == layout
    rows = _docstring_table(type(env).__doc__ or "", "| slice | size | meaning | unit |")
    documented = [(name, eval(size, {"nh": nh, "J": J}), unit) for name, size, _, unit in rows]
    assert documented == [(f.name, f.size, f.unit) for f in layout.fields]
    assert env.observation_space.shape == (layout.size,)
    obs, _ = env.reset(seed=2)
    d, s = env.data, env.scene
    np.testing.assert_array_equal(obs[layout.slice("hand qpos")], d.qpos[s.hand_qpos_adr])
    np.testing.assert_array_equal(obs[layout.slice("hand qvel")], d.qvel[s.hand_dof_adr])
    np.testing.assert_array_equal(obs[layout.slice("wrist quaternion")], d.xquat[s.root_body_id])
    np.testing.assert_array_equal(
        obs[layout.slice("keypoints")], d.site_xpos[s.kp_site_ids].ravel()
    )
    np.testing.assert_array_equal(obs[layout.slice("goal")], env.task.goal)
    with pytest.raises(InvalidChoiceError, match="observation entry"):
        layout.slice("keypoint")


def test_info_keys_are_the_documented_ones():
    env = gym.make(LAPTOP)
    _, info = env.reset(seed=0)
    assert set(info) == {"success", "instruction", "joint_error", "num_contacts", "diverged"}
    _, _, _, _, info = env.step(env.action_space.sample())
    assert list(info) == [
        "success", "instruction", "joint_error", "num_contacts", "diverged", *REWARD_PARTS
    ]  # fmt: skip
    assert isinstance(info["success"], bool) and isinstance(info["num_contacts"], int)


# ---------------------------------------------------------------------------- the reader
def _naive_observation(env) -> np.ndarray:
    """The observation as direct numpy expressions (the code the reader replaced)."""
    d, s = env.data, env.scene
    q = d.qpos[s.obj_qpos_adr]
    sid = s.region_site_ids[env._region]
    Rp = d.site_xmat[s.palm_site_id].reshape(3, 3) @ s.palm_flip
    rel = Rp.T @ d.site_xmat[sid].reshape(3, 3)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rel.ravel())
    return np.concatenate(
        (d.qpos[s.hand_qpos_adr], d.qvel[s.hand_dof_adr], d.xpos[s.root_body_id],
         d.xquat[s.root_body_id], d.site_xpos[s.kp_site_ids].ravel(), q, d.qvel[s.obj_dof_adr],
         env.task.goal, env.task.goal - q, (d.site_xpos[sid] - d.site_xpos[s.palm_site_id]) @ Rp,
         quat)
    )  # fmt: skip


@pytest.mark.parametrize("env_name", [LAPTOP, "haoi_envs/Scissors-Shadow-v0"])
def test_the_reader_equals_the_direct_expressions_with_any_index_tables(env_name, monkeypatch):
    env = gym.make(env_name).unwrapped
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    for _ in range(14):
        env.step(approach_action(env, rng))
    assert env.data.ncon > 0
    np.testing.assert_array_equal(env.observation(), _naive_observation(env))
    parts, _ = env.scene.contacts(env.data)
    direct = int(np.count_nonzero(parts == env._moved_part))
    assert env._reader.num_contacts() == direct
    monkeypatch.setattr(scene_reader, "PYTHON_CONTACT_SCAN", 0)  # the numpy scan
    assert env._reader.num_contacts() == direct
    # Index tables that are not runs (gathered, not copied): a reversed hand, shuffled sites.
    scene = copy.copy(env.scene)
    scene.hand_qpos_adr = scene.hand_qpos_adr[::-1].copy()
    scene.hand_dof_adr = scene.hand_dof_adr[::-1].copy()
    scene.kp_site_ids = rng.permutation(scene.kp_site_ids)
    env.scene = scene
    env._reader = SceneReader(scene, env.task, env._moved_part)
    env._reader.bind(env.data)
    env._reader.set_region(env._region)
    np.testing.assert_array_equal(env.observation(), _naive_observation(env))
