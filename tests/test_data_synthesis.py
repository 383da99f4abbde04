"""Grasps and physics-validated sequences: geometry, consistency of the record, rejection."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haoi_envs.data.build import BuildConfig, Unit
from haoi_envs.data.grasps import (
    finger_poses,
    movable_regions,
    plan_grasp,
    sample_grasp_points,
    strategy_for,
)
from haoi_envs.data.mounted_hand import canonical_hand_qpos, euler_xyz_matrix, mount_rotation
from haoi_envs.data.schema import REJECTION_REASONS, SequenceRecord
from haoi_envs.data.synthesis import SequenceSimulator, smoothstep, synthesize_unit
from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.mano_embodiment import ManoEmbodiment
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from haoi_envs.objects import make_object


@pytest.fixture(scope="module")
def laptop():
    return make_object("laptop", 0)


@pytest.fixture(scope="module")
def laptop_sim(laptop):
    return SequenceSimulator(laptop, 0)


@pytest.fixture(scope="module")
def laptop_unit():
    cfg = BuildConfig(out="unused", categories=("laptop",), grasps_per_instance=10, seed=3)
    return synthesize_unit(Unit("laptop", 1), cfg)


def test_grasp_points_lie_in_regions_of_movable_parts(laptop):
    pts = sample_grasp_points(laptop, 50, seed=2)
    assert len(pts) == 50
    allowed = set(movable_regions(laptop))
    for gp in pts:
        r = laptop.grasp_regions[gp.region]
        assert gp.region in allowed and gp.part == r.part == "screen"
        assert r.contains(gp.point_local[None], 0.004)[0]
        sd = laptop.part_signed_distances(
            (laptop.part_pose(gp.part) @ np.r_[gp.point_local, 1.0])[:3][None]
        )
        assert abs(sd.min()) < 2e-3  # on the surface
    again = sample_grasp_points(laptop, 50, seed=2)
    assert all(
        np.array_equal(a.point_local, b.point_local) for a, b in zip(pts, again, strict=True)
    )
    assert len({gp.region for gp in pts}) >= 2  # edge and corners
    with pytest.raises(InvalidArgumentError):
        sample_grasp_points(laptop, 0)


def test_strategies_per_region_label():
    assert strategy_for("front edge", "open") == "hook"
    assert strategy_for("front edge", "close") == "push"
    assert strategy_for("handle", "open") == strategy_for("handle", "close") == "wrap"
    assert strategy_for("finger ring", "open") == "pinch"
    with pytest.raises(InvalidChoiceError):
        strategy_for("handle", "lift")


def test_finger_poses_respect_joint_limits():
    from haoi_envs.hand import HINGE_LIMITS

    for name, (o, c) in finger_poses().items():
        for v in (o, c):
            assert v.shape == (21,)
            assert np.all(v >= HINGE_LIMITS[:, 0] - 1e-9) and np.all(
                v <= HINGE_LIMITS[:, 1] + 1e-9
            ), name


def test_planned_hand_frames_are_rotations_and_near_the_point(laptop):
    pts = sample_grasp_points(laptop, 20, seed=0)
    rng = np.random.default_rng(0)
    for k, gp in enumerate(pts):
        task = "open" if k % 2 else "close"
        q = np.array([0.4])
        plan = plan_grasp(laptop, gp, task, q, rng)
        R = plan.wrist_rot
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) > 0.999
        assert np.linalg.norm(plan.wrist_pos - plan.point) < 0.2  # a hand length away at most
        assert abs(np.linalg.norm(plan.approach) - 1) < 1e-9


def test_mount_turns_joint_rotation_into_the_first_hinge():
    rng = np.random.default_rng(1)
    for _ in range(5):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        M = mount_rotation(u)
        np.testing.assert_allclose(M[:, 0], u, atol=1e-12)
        abc = rng.uniform(-1, 1, 3)
        d = 0.7
        lhs = Rotation.from_rotvec(u * d).as_matrix() @ M @ euler_xyz_matrix(abc)
        rhs = M @ euler_xyz_matrix(abc + np.array([d, 0.0, 0.0]))
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_simulated_sequence_is_consistent_with_the_canonical_hand(laptop, laptop_sim):
    sim = laptop_sim
    gp = next(g for g in sample_grasp_points(laptop, 30, seed=4)
              if laptop.grasp_regions[g.region].label == "front edge")  # fmt: skip
    q0, q1 = np.array([0.3]), np.array([1.4])
    plan = plan_grasp(laptop, gp, "open", q0, np.random.default_rng(0))
    att = sim.run(plan, q0, q1)
    assert att.ok, (att.reason, att.detail)
    T = att.hand_qpos.shape[0]
    assert T == 100 and att.keypoints.shape == (T, 21, 3)
    assert abs(att.object_q[-1, 0] - 1.4) <= sim.tol and abs(att.object_q[0, 0] - 0.3) < 0.05
    assert np.all(np.diff(att.object_q[:, 0]) > -0.02)  # opens monotonically (within jitter)
    assert att.penetration.max() < 0.002 and (att.moved_contacts > 0).mean() > 0.95
    # Replaying the canonical hand qpos in the standard (unmounted) scene gives the keypoints.
    scene = ManipulationScene(laptop, ManoEmbodiment())
    d = mujoco.MjData(scene.model)
    for t in (0, 50, T - 1):
        d.qpos[scene.hand_qpos_adr] = att.hand_qpos[t]
        scene.set_object_q(d, att.object_q[t])
        mujoco.mj_kinematics(scene.model, d)
        np.testing.assert_allclose(scene.keypoints(d), att.keypoints[t], atol=1e-6)
    # And the MANO parameters from those joints give the same keypoints in the torch model.
    from haoi_envs.hand import forward_numpy, qpos_to_params

    rot, trans, pose = qpos_to_params(att.hand_qpos[[0, T - 1]])
    out = forward_numpy(rot, pose, trans)
    kp = out.keypoints if hasattr(out, "keypoints") else out["keypoints"]
    np.testing.assert_allclose(kp, att.keypoints[[0, T - 1]], atol=2e-4)


def test_unreachable_grasp_is_rejected_with_a_reason(laptop, laptop_sim):
    gp = sample_grasp_points(laptop, 5, seed=1)[0]
    q0, q1 = np.array([0.3]), np.array([1.4])
    plan = plan_grasp(laptop, gp, "open", q0, np.random.default_rng(0))
    far = type(plan)(**{**plan.__dict__, "wrist_pos": plan.wrist_pos + np.array([0.0, 0.0, 0.3])})
    att = laptop_sim.run(far, q0, q1)
    assert not att.ok and att.reason == "grasp_failed"


def test_unit_records_are_valid_and_captions_match(laptop_unit):
    res = laptop_unit
    assert len(res.records) + len(res.rejected) == 10
    assert len(res.records) >= 5
    for r in res.rejected:
        assert r.reason in REJECTION_REASONS and r.detail
    for rec in res.records:
        assert isinstance(rec, SequenceRecord) and rec.num_frames == 100
        dq = rec.object_q[-1, rec.joint] - rec.object_q[0, rec.joint]
        assert np.sign(dq) == (1 if rec.task == "open" else -1)
        assert abs(rec.object_q[-1, rec.joint] - rec.goal[rec.joint]) < np.radians(5.0) + 1e-6
        assert rec.penetration.max() < 0.002
        np.testing.assert_allclose(np.linalg.norm(rec.object_J, axis=1),
                                   np.abs(rec.object_q[:, rec.joint]), atol=1e-5)  # fmt: skip
        np.testing.assert_allclose(rec.hand_trans, rec.keypoints[:, 0], atol=1e-5)  # wrist
        assert "screen" in rec.caption and rec.caption != rec.instruction
        assert rec.grasp_label in rec.caption
        np.testing.assert_allclose(rec.grasp_dir, rec.grasp_point - make_object("laptop", 1)
                                   .center_of_mass(rec.start), atol=1e-9)  # fmt: skip
    assert len({r.caption for r in res.records}) == len(res.records)
    assert {"joint_names", "object_name"} <= set(res.attrs)


def test_smoothstep_profile():
    x = np.linspace(0, 1, 11)
    y = smoothstep(x)
    assert y[0] == 0 and y[-1] == 1 and np.all(np.diff(y) >= 0)
    assert smoothstep(np.array([0.5]))[0] == pytest.approx(0.5)


def test_canonical_qpos_keeps_fingers_and_maps_slides():
    M = mount_rotation([0.0, 1.0, 0.0])
    q = np.zeros((2, 27))
    q[:, :3] = [0.1, 0.2, 0.3]
    q[:, 6:] = 0.25
    out = canonical_hand_qpos(M, q)
    np.testing.assert_allclose(out[:, :3], np.tile(M @ [0.1, 0.2, 0.3], (2, 1)))
    np.testing.assert_allclose(out[:, 6:], 0.25)
    np.testing.assert_allclose(euler_xyz_matrix(out[0, 3:6]), M, atol=1e-12)


def test_drawn_task_settings_cover_the_range_in_both_directions():
    from haoi_envs.data.synthesis import MIN_TASK_SPAN, SynthesisConfig, sampled_task_settings

    drawn = [s for seed in range(60) for s in sampled_task_settings(seed, 10)]
    assert sampled_task_settings(7, 10) == sampled_task_settings(7, 10)
    assert sampled_task_settings(7, 10) != sampled_task_settings(8, 10)
    assert [k for k, _, _ in sampled_task_settings(0, 4)] == ["open", "close", "open", "close"]
    for kind, a, b in drawn:
        assert 0.0 <= min(a, b) and max(a, b) <= 1.0
        assert (b - a if kind == "open" else a - b) >= MIN_TASK_SPAN - 1e-9
    opens = np.array([b for k, _, b in drawn if k == "open"])
    closes = np.array([b for k, _, b in drawn if k == "close"])
    # Every fifth of the range is asked for as an opening's goal, and closings stop part-way
    # as well as fully closed (the table's ten settings had one value per cluster).
    assert np.histogram(opens, bins=4, range=(0.2, 1.0))[0].min() > 0
    assert (closes == 0).mean() > 0.2 and (closes > 0.4).any()
    assert len({round(b, 6) for b in opens}) == len(opens)
    with pytest.raises(InvalidChoiceError, match="uniform"):
        SynthesisConfig(task_sampling="random")


def test_the_table_of_settings_is_still_available():
    from haoi_envs.data.synthesis import TASK_FRACTIONS

    cfg = BuildConfig(out="unused", categories=("laptop",), grasps_per_instance=4, seed=3,
                      targets_per_instance=2, options={"task_sampling": "table"})  # fmt: skip
    res = synthesize_unit(Unit("laptop", 1), cfg)
    rng = make_object("laptop", 1).joint_ranges[0]
    for rec in res.records:
        goal = (rec.goal[rec.joint] - rng[0]) / (rng[1] - rng[0])
        assert min(abs(goal - b) for _, _, b in TASK_FRACTIONS[:2]) < 0.04


def test_path_duration_times_the_grasp_points_path_within_the_bounds():
    from haoi_envs.data.synthesis import SynthesisConfig
    from haoi_envs.data.synthesis_motion import MIN_ARC_RADIUS, path_duration

    cfg = SynthesisConfig()
    z, o = np.array([0.0, 0.0, 1.0]), np.zeros(3)
    arc = path_duration("revolute", z, o, np.array([0.2, 0.0, 0.5]), 1.5, cfg)  # r = 0.2 m
    assert arc == pytest.approx(1.5 * 0.2 / cfg.speed)
    near = path_duration("revolute", z, o, np.array([0.01, 0.0, 0.0]), -1.5, cfg)  # r < 5 cm
    assert near == pytest.approx(max(cfg.min_motion_s, 1.5 * MIN_ARC_RADIUS / cfg.speed))
    assert path_duration("prismatic", z, o, o, 0.3, cfg) == pytest.approx(0.3 / cfg.speed)
    assert path_duration("prismatic", z, o, o, 0.01, cfg) == cfg.min_motion_s
    assert path_duration("revolute", z, o, np.array([0.5, 0, 0]), 3.0, cfg) == cfg.max_motion_s


def test_decoded_timing_reproduces_the_synthesis_period(laptop_unit):
    """A decoded motion's period (:func:`policies.lm.motion_timing.decoded_timestep`) applied to
    synthesised sequences gives back their own period: the grasp point read from the fingertips
    on the moved part, the span from the recorded joint values."""
    from policies.lm.motion_timing import decoded_timestep

    obj = make_object("laptop", 1)
    ratios = [
        decoded_timestep(rec.keypoints, rec.object_q, obj, rec.joint) / rec.timestep
        for rec in laptop_unit.records
    ]
    assert np.median(ratios) == pytest.approx(1.0, abs=0.05)
    assert np.mean(np.abs(np.array(ratios) - 1.0) < 0.2) >= 0.6
    assert min(ratios) > 0.4 and max(ratios) < 1.5
