"""One test over every registered environment id (like dm_control's suite_test.py)."""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import haoi_envs  # noqa: F401
from haoi_envs.constants import CATEGORIES
from haoi_envs.envs.registration import articulated_id, env_id, registered_ids
from haoi_envs.errors import HaoiError, InvalidArgumentError, InvalidChoiceError

IDS = registered_ids(articulated=True)
TINY_CABINET = Path(__file__).parent / "data" / "tiny_cabinet.xml"
"""A small imported MJCF object (primitives only) for the ``Articulated-<Hand>-v0`` ids."""


def _make_kwargs(env_name: str) -> dict:
    """The tiny imported object for the ids that need ``object=``; nothing for the others."""
    return {"object": str(TINY_CABINET)} if "/Articulated-" in env_name else {}


def _make(env_name: str) -> gym.Env:
    return gym.make(env_name, **_make_kwargs(env_name))


def test_every_category_registered_for_the_mano_hand():
    ids = registered_ids("MANO")
    assert ids == [env_id(c) for c in CATEGORIES]
    assert registered_ids("MANO", articulated=True) == [*ids, "haoi_envs/Articulated-MANO-v0"]
    assert articulated_id("Shadow") == "haoi_envs/Articulated-Shadow-v0"
    assert articulated_id("MANO") in gym.registry and articulated_id("Shadow") in gym.registry
    assert "haoi_envs/Laptop-MANO-v0" in gym.registry
    assert gym.spec("haoi_envs/Laptop-MANO-v0").max_episode_steps == 200


@pytest.mark.parametrize("env_name", IDS)
def test_gymnasium_and_sb3_check_env(env_name):
    env = _make(env_name)
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        # Unbounded observations are the MuJoCo-environment convention (as in gymnasium's own).
        warnings.filterwarnings("ignore", message=".*infinity.*", category=UserWarning)
        gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(_make(env_name).unwrapped, warn=True)
    env.close()


def _rollout(env, seed, steps=8):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append(obs)
        out.append(np.array([r]))
    return np.concatenate([np.ravel(o) for o in out])


@pytest.mark.parametrize("env_name", IDS)
def test_deterministic_under_seed_and_pickles(env_name):
    a = _rollout(_make(env_name), 7)
    b = _rollout(_make(env_name), 7)
    np.testing.assert_array_equal(a, b)
    env = _make(env_name).unwrapped
    env2 = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(_rollout(env2, 7), a)
    assert type(env2) is type(env) and env2.category == env.category


@pytest.mark.parametrize("env_name", IDS)
def test_one_second_of_random_control_is_finite_and_warning_free(env_name):
    env = _make(env_name).unwrapped
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    n = round(1.0 / (env.model.opt.timestep * env.frame_skip))
    for _ in range(n):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(r)
        assert not info["diverged"]
    assert all(int(w.number) == 0 for w in env.data.warning), "a MuJoCo warning was raised"
    for key in ("success", "instruction", "joint_error", "num_contacts"):
        assert key in info
    assert {k for k in info if k.startswith("reward_")} == {
        "reward_reach", "reward_contact", "reward_joint", "reward_success", "reward_ctrl"
    }  # fmt: skip


@pytest.mark.parametrize("env_name", IDS)
def test_every_model_element_is_named(env_name):
    m = _make(env_name).unwrapped.model
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: m.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: m.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: m.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: m.nsite,
        mujoco.mjtObj.mjOBJ_ACTUATOR: m.nu,
    }
    for kind, count in kinds.items():
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body
        unnamed = [i for i in range(start, count) if not mujoco.mj_id2name(m, kind, i)]
        assert not unnamed, f"unnamed {kind}: {unnamed}"


def test_observation_layout_matches_the_docstring():
    env = gym.make("haoi_envs/Laptop-MANO-v0").unwrapped
    obs, info = env.reset(seed=1)
    s = env.scene
    nh, J = s.num_hand_joints, env.obj.num_joints
    assert obs.shape == (2 * nh + 7 + 63 + 4 * J + 7,)
    kp = obs[2 * nh + 7 : 2 * nh + 7 + 63].reshape(21, 3)
    np.testing.assert_allclose(kp, env.data.site_xpos[s.kp_site_ids])
    i = 2 * nh + 7 + 63
    np.testing.assert_allclose(obs[i : i + J], env.data.qpos[s.obj_qpos_adr])
    np.testing.assert_allclose(obs[i + 2 * J : i + 3 * J], env.task.goal)
    # The hand starts a few centimetres from the grasp region, palm facing it.
    region = obs[-7:-4]
    assert 0.02 < np.linalg.norm(region) < 0.12
    assert region[2] > 0, "the grasp region should lie in front of the palm (palm z points out)"
    assert info["instruction"].startswith("Open the laptop's")


def test_task_goal_target_and_close():
    env = gym.make("haoi_envs/Cabinet-MANO-v0", task="close", variant="drawer").unwrapped
    env.reset(seed=0)
    assert env.obj.joint_type == "prismatic"
    assert env.task.goal[0] == env.obj.joint_ranges[0, 0]
    assert env.task.start[0] > env.task.goal[0]
    assert "Close the cabinet's" in env.task.instruction
    lo, hi = env.obj.joint_ranges[0]
    env = gym.make("haoi_envs/Laptop-MANO-v0", target=1.2).unwrapped
    assert env.task.goal[0] == pytest.approx(1.2)
    assert "69 degrees" in env.task.instruction
    with pytest.raises(InvalidArgumentError, match="outside its range"):
        gym.make("haoi_envs/Laptop-MANO-v0", target=10.0)


def test_random_instance_each_reset():
    env = gym.make("haoi_envs/Box-MANO-v0", instance=None).unwrapped
    env.reset(seed=0)
    s0 = tuple(env.obj.size_m)
    env.reset()
    s1 = tuple(env.obj.size_m)
    assert s0 != s1
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


def test_point_cloud_observation_moves_with_the_joint():
    env = gym.make("haoi_envs/Laptop-MANO-v0", obs_mode="state+points", num_points=256).unwrapped
    obs, _ = env.reset(seed=0)
    assert obs["points"].shape == (256, 3) and obs["point_labels"].shape == (256, 2)
    assert env.observation_space.contains(obs)
    moving = obs["point_labels"][:, 0] == 1
    assert 0 < moving.sum() < 256 and obs["point_labels"][:, 1].sum() > 0
    before = obs["points"].copy()
    env.scene.set_object_q(env.data, env.obj.joint_ranges[:, 1])
    mujoco.mj_forward(env.model, env.data)
    after = env.point_cloud()
    moved = np.linalg.norm(after - before, axis=1)
    assert moved[moving].min() >= 0 and moved[moving].max() > 0.01
    np.testing.assert_allclose(moved[~moving], 0.0, atol=1e-6)
    # Points lie on the object's surface at that joint state.
    sd = env.obj.signed_distance(after.astype(np.float64), env.obj.joint_ranges[:, 1])
    assert np.abs(sd).max() < 2e-3


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(InvalidChoiceError, match="Did you mean 'laptop'"):
        gym.make("haoi_envs/Laptop-MANO-v0", category="laptp")
    with pytest.raises(InvalidChoiceError, match="instance"):
        gym.make("haoi_envs/Laptop-MANO-v0", instance=10_000)
    with pytest.raises(InvalidChoiceError, match="'open', 'close'"):
        gym.make("haoi_envs/Laptop-MANO-v0", task="lift")
    with pytest.raises(InvalidChoiceError, match="obs_mode"):
        gym.make("haoi_envs/Laptop-MANO-v0", obs_mode="pixels")
    env = gym.make("haoi_envs/Laptop-MANO-v0").unwrapped
    env.reset(seed=0)
    before = env.data.qpos.copy()
    a = np.zeros(env.action_space.shape, np.float32)
    a[3] = np.nan
    with pytest.raises(InvalidArgumentError, match=r"NaN or infinite values at indices \[3\]"):
        env.step(a)
    np.testing.assert_array_equal(env.data.qpos, before)
    with pytest.raises(InvalidArgumentError, match="shape"):
        env.step(np.zeros(3))
    assert issubclass(InvalidChoiceError, HaoiError)


def test_diverging_simulation_truncates_with_finite_observation():
    env = gym.make("haoi_envs/Laptop-MANO-v0").unwrapped
    env.reset(seed=0)
    env.data.qvel[:] = 1e12  # blows up the integrator
    obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert trunc and info["diverged"]
    assert np.isfinite(obs).all() and np.isfinite(r)
    obs, *_ = env.reset(seed=0)
    assert np.isfinite(obs).all()


def test_async_vector_env():
    envs = gym.make_vec("haoi_envs/Laptop-MANO-v0", num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=0)
    assert obs.shape[0] == 2
    obs, r, term, trunc, info = envs.step(envs.action_space.sample())
    assert r.shape == (2,) and np.isfinite(obs).all()
    envs.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_name", IDS)
def test_async_vector_env_every_id(env_name):
    kw = _make_kwargs(env_name)
    envs = gym.make_vec(env_name, num_envs=2, vectorization_mode="async", **kw)
    single = gym.make(env_name, **kw)
    try:
        obs, _ = envs.reset(seed=0)  # sub-environments are seeded 0 and 1
        one, _ = single.reset(seed=0)
        assert obs.shape == (2, *single.observation_space.shape)
        np.testing.assert_allclose(obs[0], one, rtol=1e-6, atol=1e-8)
        envs.action_space.seed(0)
        action = envs.action_space.sample()
        obs, reward, terminated, truncated, _ = envs.step(action)
        one, r, term, trunc, _ = single.step(action[0])
        np.testing.assert_allclose(obs[0], one, rtol=1e-6, atol=1e-8)
        assert reward[0] == pytest.approx(r) and bool(terminated[0]) == term
        assert np.isfinite(reward).all() and bool(truncated[0]) == trunc
    finally:
        envs.close()
        single.close()


def test_rgb_render():
    env = gym.make("haoi_envs/Stapler-MANO-v0", render_mode="rgb_array", width=96, height=80)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (80, 96, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a blank frame
    env.close()


def test_dm_env_view_steps_the_same_task():
    import dm_env

    from haoi_envs.envs.dm_env_view import load

    env = load("laptop", seed=0)
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST
    spec = env.action_spec()
    gym_env = gym.make("haoi_envs/Laptop-MANO-v0").unwrapped
    g_obs, _ = gym_env.reset(seed=0)
    np.testing.assert_allclose(ts.observation["state"], g_obs)
    a = np.full(spec.shape, 0.2)
    ts = env.step(a)
    g_obs, g_r, *_ = gym_env.step(a)
    assert ts.step_type == dm_env.StepType.MID
    np.testing.assert_allclose(ts.observation["state"], g_obs, atol=1e-9)
    assert ts.reward == pytest.approx(g_r)
    assert env.observation_spec()["state"].shape == g_obs.shape


def test_a_task_that_would_succeed_at_once_is_refused():
    from haoi_envs.envs.manipulation_task import SUCCESS_TOLERANCE, ManipulationTask
    from haoi_envs.objects import make_object

    obj = make_object("laptop", 0)
    lo, hi = (float(v) for v in obj.joint_ranges[0])
    tol = SUCCESS_TOLERANCE[obj.joint_type]
    with pytest.raises(InvalidArgumentError, match=r"within the success tolerance.*give a target "
                       "above"):  # fmt: skip
        ManipulationTask.make(obj, "open", target=lo + 0.5 * tol)
    with pytest.raises(InvalidArgumentError, match="give a target below"):
        ManipulationTask.make(obj, "close", target=hi - 0.5 * tol)  # starts fully open
    task = ManipulationTask.make(obj, "open", target=lo + 2 * tol)
    with pytest.raises(InvalidArgumentError, match="would succeed before the hand moves"):
        ManipulationTask("open", 0, task.start, task.start.copy(), tol, "Open it.")
    with pytest.raises(InvalidArgumentError, match="within the success tolerance"):
        gym.make("haoi_envs/Laptop-MANO-v0", target=lo + 0.5 * tol).unwrapped.reset()


TWO_JOINT_URDF = """<?xml version="1.0"?>
<robot name="tiny_chest">
  <link name="body"><collision><geometry><box size="0.3 0.3 0.3"/></geometry></collision></link>
  <link name="lid"><collision><origin xyz="0.15 0 0.005"/>
    <geometry><box size="0.3 0.3 0.01"/></geometry></collision></link>
  <link name="drawer"><collision><origin xyz="0.01 0 0"/>
    <geometry><box size="0.02 0.2 0.08"/></geometry></collision></link>
  <joint name="lid_hinge" type="revolute"><origin xyz="-0.15 0 0.15"/><axis xyz="0 -1 0"/>
    <parent link="body"/><child link="lid"/><limit lower="0" upper="1.5"/></joint>
  <joint name="drawer_slide" type="prismatic"><origin xyz="0.15 0 -0.05"/><axis xyz="1 0 0"/>
    <parent link="body"/><child link="drawer"/><limit lower="0" upper="0.2"/></joint>
</robot>
"""


def test_articulated_ids_take_an_imported_object(tmp_path):
    from haoi_envs.objects import load_object

    env = gym.make(articulated_id("MANO"), object=TINY_CABINET, task="close", target=0.2)
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    assert u.obj.name == "tiny_cabinet" and u.category == "custom" and u.instance is None
    assert info["instruction"] == "Close the door to 11 degrees."
    assert u.task.goal[0] == pytest.approx(0.2) and u.task.start[0] > 0.2
    env.step(env.action_space.sample())
    obj = u.obj
    env.reset(seed=1)
    assert u.obj is obj  # an imported object stays across resets
    # An ArticulatedObject, with its own regions.
    knob = load_object(TINY_CABINET, {"knob": "knob"})
    u = gym.make(articulated_id("MANO"), object=knob).unwrapped
    assert u.obj is knob and u.obj.grasp_regions[0].label == "knob"
    # A URDF with a revolute and a prismatic joint: joint= picks one, in its own units.
    urdf = tmp_path / "chest.urdf"
    urdf.write_text(TWO_JOINT_URDF)
    u = gym.make(articulated_id("MANO"), object=urdf, joint=1, target=0.1).unwrapped
    obs, info = u.reset(seed=0)
    assert u.obj.joint_type == "mixed" and u.task.tolerance == pytest.approx(0.02)
    assert info["instruction"] == "Open the drawer to 10 centimetres."
    assert u.observation_space.contains(obs)


def test_articulated_ids_refuse_what_does_not_fit(tmp_path):
    with pytest.raises(InvalidArgumentError, match=r"no object: pass object=.*'laptop'"):
        gym.make(articulated_id("MANO"))
    with pytest.raises(InvalidArgumentError, match="Articulated-<Hand>-v0 id"):
        gym.make("haoi_envs/Laptop-MANO-v0", object=TINY_CABINET)
    with pytest.raises(InvalidArgumentError, match="object must be a path"):
        gym.make(articulated_id("MANO"), object=3)
    with pytest.raises(InvalidChoiceError, match="joint index"):
        gym.make(articulated_id("MANO"), object=TINY_CABINET, joint=1)
    note = tmp_path / "notes.txt"
    note.write_text("not a model\n")
    with pytest.raises(HaoiError, match=r"notes.txt is not an XML URDF or MJCF file") as e:
        gym.make(articulated_id("MANO"), object=note)
    assert "\n" not in str(e.value)
