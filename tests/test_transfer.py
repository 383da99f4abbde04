"""Functional retargeting: the ``"object"`` mode, the tracking expert's reference, and the
command line that retargets and replays a dataset sequence with its object.

Data: one physics-valid scissors sequence (a finger-ring pinch), built once per session with the
project's own dataset builder.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from haoi_envs.model_names import joint_qpos_adr
from robots.retarget import RetargetConfig, Retargeter
from robots.retarget.inputs import mano_keypoints
from robots.retarget.object_scene import BoundRetargeter, ObjectRetargeters, object_retargeter
from robots.retarget.object_terms import SEGMENTS

MANO_KEYS = ("hand_rot", "hand_pose", "hand_trans", "hand_shape")


@pytest.fixture(scope="session")
def scissors(tmp_path_factory):
    """(dataset dir, the record of its first sequence): one scissors instance."""
    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.data.build import BuildConfig, build_dataset

    out = tmp_path_factory.mktemp("transfer") / "data"
    build_dataset(
        BuildConfig(out=str(out), categories=("scissors",), instances_per_category=1,
                    grasps_per_instance=3, targets_per_instance=2, workers=1, seed=0),
        progress=False,
    )  # fmt: skip
    ds = HaoiLangDataset(out, split=None, verify=False)
    assert len(ds) >= 1
    rec = ds.raw(0)
    ds.close()
    return out, rec


def _mano(rec: dict) -> list[np.ndarray]:
    return [np.asarray(rec[k], dtype=np.float64) for k in MANO_KEYS]


def _penetration(rt: Retargeter, qpos: np.ndarray, object_q: np.ndarray) -> np.ndarray:
    """(T,) deepest hand-object overlap per frame (m), the object at ``object_q``."""
    m = rt.model
    d = mujoco.MjData(m)
    assert rt.obj is not None
    adr = joint_qpos_adr(m, rt.names.joint_names)
    obj_adr = joint_qpos_adr(m, [f"obj/{j.name}" for j in rt.obj.joints])
    geom = mujoco.mjtObj.mjOBJ_GEOM
    geoms = {mujoco.mj_name2id(m, geom, g) for g in rt.names.collision_geom_names}
    out = np.zeros(len(qpos))
    for t, q in enumerate(qpos):
        d.qpos[adr], d.qpos[obj_adr] = q, object_q[t]
        mujoco.mj_forward(m, d)
        for k in range(d.ncon):
            g1, g2 = (int(g) for g in d.contact.geom[k])
            if (g1 in geoms) != (g2 in geoms):
                out[t] = max(out[t], -float(d.contact.dist[k]))
    return out


@pytest.fixture(scope="session")
def retargeted(scissors):
    """Plain and object-mode results of the sequence, the object posed at the source's joint
    values in both (no carry to the env's start), the object mode without its press."""
    _, rec = scissors
    base = RetargetConfig(scale=1.0, carry_to_start=False, contact_press=0.0)
    out = {}
    for mode in ("keypoints", "object"):
        rt = object_retargeter("scissors", int(rec["instance"]), str(rec["variant"]),
                               base.replace(mode=mode))  # fmt: skip
        out[mode] = (rt, BoundRetargeter.for_record(rt, rec).retarget_mano(*_mano(rec)))
    return out


def test_mode_is_validated_and_the_error_lists_the_modes():
    assert RetargetConfig().mode == "keypoints"  # plain stays the default
    with pytest.raises(InvalidChoiceError, match=r"keypoints.*object"):
        RetargetConfig(mode="objects")
    cfg = RetargetConfig(mode="object")
    assert RetargetConfig.from_json(cfg.to_json()) == cfg


def test_object_mode_keeps_the_hand_out_of_the_part(scissors, retargeted):
    _, rec = scissors
    q = np.asarray(rec["object_q"], dtype=np.float64)
    plain = _penetration(retargeted["keypoints"][0], retargeted["keypoints"][1].qpos, q)
    obj = _penetration(retargeted["object"][0], retargeted["object"][1].qpos, q)
    # Plain keypoints put robot geoms millimetres inside the ring; the object mode keeps the
    # IK pose (before its press) out, the first frame included.
    assert plain.max() > 2e-3
    assert obj.max() < 1e-3 and obj[0] < 1e-3
    assert obj.mean() < 0.25 * plain.mean()


def test_object_mode_keeps_keypoint_error_bounded_and_converges_the_first_frame(retargeted):
    plain, obj = retargeted["keypoints"][1], retargeted["object"][1]
    e_obj = obj.keypoint_error
    assert not obj.held.any()
    assert np.nanmean(e_obj) < 0.015  # m, against the plain (human) targets
    assert np.nanmean(e_obj) <= np.nanmean(plain.keypoint_error) + 0.005
    # The first frame (where the env starts the hand) is as good as the rest.
    assert np.nanmean(e_obj[0]) < np.nanmean(e_obj[1:]) + 0.003
    np.testing.assert_allclose(obj.target_keypoints, plain.target_keypoints)


def test_object_mode_touches_the_part_where_the_human_did(scissors, retargeted):
    _, rec = scissors
    rt, res = retargeted["object"]
    terms = rt.object_terms
    q = np.asarray(rec["object_q"], dtype=np.float64)
    kp = mano_keypoints(*_mano(rec))
    part = terms.moved_part(q)
    plan = terms.contact_plan(kp, terms.part_poses(part, q), part)
    assert plan.active.any(axis=0).sum() >= 1  # the pinch's fingers
    m, d = rt.model, mujoco.MjData(rt.model)
    adr = joint_qpos_adr(m, res.joint_names)
    obj_adr = joint_qpos_adr(m, [f"obj/{j.name}" for j in rt.obj.joints])
    part_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == terms.part_body[part]
                  and (m.geom_contype[g] or m.geom_conaffinity[g])]  # fmt: skip
    fromto = np.zeros(6)
    gaps = []
    for t in range(0, len(q), 10):
        d.qpos[adr], d.qpos[obj_adr] = res.qpos[t], q[t]
        mujoco.mj_kinematics(m, d)
        for s in np.flatnonzero(plan.active[t]):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, rt.names.prefix + SEGMENTS[s][5])
            gaps.append(min(mujoco.mj_geomDistance(m, d, g, p, 0.1, fromto) for p in part_geoms))
    assert np.median(gaps) < 0.006  # m: the contact gap (3 mm) plus the keypoints' pull


def test_press_and_carry_to_start(scissors):
    _, rec = scissors
    rt = ObjectRetargeters().get("scissors", int(rec["instance"]), str(rec["variant"]), "object")
    terms = rt.object_terms
    q = np.asarray(rec["object_q"], dtype=np.float64)
    start = q[0] + 0.1
    q_ik = terms.anticipated_q(q, start)
    np.testing.assert_allclose(q_ik[0], start)  # the env's start
    np.testing.assert_allclose(q_ik[-1], q[-1])  # the source's end
    part = terms.moved_part(q)
    src, ik = terms.part_poses(part, q), terms.part_poses(part, q_ik)
    pts = mano_keypoints(*_mano(rec))
    carried = terms.carry(pts, src, ik)
    # Rigidly with the part: distances to the part's origin are kept.
    before = np.linalg.norm(pts - src[:, None, :3, 3], axis=-1)
    after = np.linalg.norm(carried - ik[:, None, :3, 3], axis=-1)
    np.testing.assert_allclose(before, after, atol=1e-9)
    # The press moves the contacting fingers (the plain IK pose is what the keypoint error is of).
    pressed = BoundRetargeter(rt, q, start).retarget_mano(*_mano(rec))
    unpressed_rt = object_retargeter(
        "scissors", int(rec["instance"]), str(rec["variant"]),
        RetargetConfig(scale=1.0, mode="object", contact_press=0.0),
    )  # fmt: skip
    unpressed = BoundRetargeter(unpressed_rt, q, start).retarget_mano(*_mano(rec))
    np.testing.assert_allclose(pressed.qpos[:, :6], unpressed.qpos[:, :6], atol=1e-12)
    assert np.abs(pressed.qpos[:, 6:] - unpressed.qpos[:, 6:]).max() > 0.02
    with pytest.raises(InvalidArgumentError, match="object_start"):
        BoundRetargeter(rt, q, np.zeros(3)).retarget_mano(*_mano(rec))


def test_object_mode_without_an_object_is_the_plain_mode(scissors):
    _, rec = scissors
    kp = mano_keypoints(*_mano(rec))[:12]
    plain = Retargeter(RetargetConfig(scale=1.0)).retarget(kp)
    obj = Retargeter(RetargetConfig(scale=1.0, mode="object")).retarget(kp)
    np.testing.assert_array_equal(plain.qpos, obj.qpos)


def test_expert_reference_respects_the_wrist_limits_and_squeezes_flexion_only():
    from robots.demos.config import tracking_squeeze
    from robots.demos.expert import FLEX_SUFFIXES, retime

    step = np.array([0.01] * 3 + [0.05] * 3)
    t = np.zeros((5, 26))
    t[:, 0] = [0.0, 0.03, 0.06, 0.06, 0.06]  # 3 steps' travel per step: too fast
    out = retime(t, step, 0.8)
    assert np.abs(np.diff(out[:, :6], axis=0)).max() <= 0.008 + 1e-12
    assert out[0, 0] == 0.0 and out[-1, 0] == 0.06 and len(out) > len(t)
    slow = np.cumsum(np.full((4, 26), 0.001), axis=0)
    np.testing.assert_array_equal(retime(slow, step, 0.8), slow)
    assert not any(s.endswith("J3") for s in FLEX_SUFFIXES)  # J3 is the knuckle's abduction
    assert tracking_squeeze("scissors", "object", 0.2) == 0.0
    assert tracking_squeeze("scissors", "keypoints", 0.2) == 0.2
    assert tracking_squeeze("laptop", "object", 0.2) == 0.2


def test_wilson_interval_of_the_benchmark():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_transfer.py"
    spec = importlib.util.spec_from_file_location("bench_transfer", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclasses resolve their module
    try:
        spec.loader.exec_module(bench)
    finally:
        del sys.modules[spec.name]
    lo, hi = bench.wilson(30, 30)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.8865, abs=1e-3)
    lo, hi = bench.wilson(15, 30)
    assert lo == pytest.approx(1 - hi) and 0.3 < lo < 0.5
    assert bench.sequence_indices(10, 3) == [0, 4, 9]
    rows = bench.row_settings(["keypoints", "object"], [0.0, 0.75])  # 0.75: the builder's default
    assert [r[0] for r in rows] == [
        "keypoints, overshoot 0",
        "keypoints",
        "object, overshoot 0",
        "object",
    ]
    assert rows[2][1:] == ("object", 0.0, 0)
    # Refinements only in the object mode: the keypoint rows are not repeated.
    rows = bench.row_settings(["keypoints", "object"], [0.75], [0, 4])
    assert [r[0] for r in rows] == ["keypoints", "object", "object, refined 4"]
    assert rows[2][1:] == ("object", 0.75, 4)


def test_cli_retargets_and_replays_a_dataset_sequence_with_its_object(scissors, tmp_path, capsys):
    import argparse

    from robots.cli import register as register_retarget
    from robots.replay.cli import register as register_replay
    from robots.retarget.result import RetargetResult

    data, rec = scissors
    parser = argparse.ArgumentParser(prog="haoi")
    sub = parser.add_subparsers(dest="command")
    register_retarget(sub)
    register_replay(sub)

    def run(*argv: str) -> int:
        args = parser.parse_args(list(argv))
        return args.func(args)

    out = tmp_path / "r.npz"
    assert run("retarget", str(data), "--index", "0", str(out), "--mode", "object") == 0
    assert "mode object" in capsys.readouterr().out
    result = RetargetResult.load(out)
    assert result.scale == 1.0 and '"mode": "object"' in result.config_json
    assert result.num_frames == len(rec["object_q"])
    with pytest.raises(InvalidArgumentError, match="needs the sequence's object"):
        run("retarget", str(out), str(tmp_path / "x.npz"), "--mode", "object")
    video = tmp_path / "r.gif"
    assert run("replay", str(out), str(video), "--data", str(data), "--index", "0",
               "--physics", "--size", "32") == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "object joint 0" in printed and "FOLLOW" in printed and video.is_file()
    tracked = tmp_path / "t.gif"
    assert run("replay", str(out), str(tracked), "--data", str(data), "--index", "0",
               "--expert", "--size", "32") == 0  # fmt: skip
    assert "tracking expert (object mode" in capsys.readouterr().out and tracked.is_file()
    with pytest.raises(InvalidArgumentError, match="drop --category"):
        run("replay", str(out), str(tmp_path / "s.gif"), "--data", str(data), "--category",
            "scissors")  # fmt: skip
    assert math.isfinite(result.keypoint_error[~result.held].mean())


def test_wrist_pose_is_the_models_and_round_trips():
    import gymnasium as gym

    from robots.shadow.wrist_pose import carry_wrist, wrist_pose, wrist_values

    env = gym.make("haoi_envs/Laptop-Shadow-v0")
    env.reset(seed=0)
    u = env.unwrapped
    m, d = u.model, u.data
    body = m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "shadow/wrist_rz")]
    rng = np.random.default_rng(0)
    for w in [rng.uniform([-0.3] * 3 + [-3.0] * 3, [0.3] * 3 + [3.0] * 3) for _ in range(5)]:
        d.qpos[u.scene.hand_qpos_adr[:6]] = w
        mujoco.mj_kinematics(m, d)
        pose = wrist_pose(w)
        np.testing.assert_allclose(pose[:3, :3], d.xmat[body].reshape(3, 3), atol=1e-9)
        np.testing.assert_allclose(pose[:3, 3], d.xpos[body], atol=1e-9)
        np.testing.assert_allclose(wrist_values(pose, w), w, atol=1e-9)  # the branch near w
        np.testing.assert_allclose(carry_wrist(w, np.eye(4)), w, atol=1e-9)
    env.close()


def test_overshoot_tail_carries_the_hand_with_the_part_past_the_goal():
    import gymnasium as gym

    from robots.demos.config import DemoBuildConfig
    from robots.demos.expert import overshoot_tail
    from robots.shadow.wrist_pose import wrist_pose

    env = gym.make("haoi_envs/Laptop-Shadow-v0")
    u = env.unwrapped
    obj, part = u.obj, u.obj.part_index(u.obj.joints[0].part)
    lo, hi = obj.joint_ranges[0]
    ref = np.zeros((7, len(u.scene.actuator_ids)))
    ref[:, :6] = [0.05, 0.0, 0.15, 0.1, -0.2, 0.3]
    ref[:, 8] = 0.4  # a finger target, held through the tail
    start, goal = 0.4, 1.0
    out = overshoot_tail(u, ref, 0, start, goal, span=0.5, steps=10)
    assert out.shape == (17, ref.shape[1])
    np.testing.assert_array_equal(out[:7], ref)
    np.testing.assert_array_equal(out[7:, 6:], np.repeat(ref[-1:, 6:], 10, axis=0))
    for k, row in enumerate(out[7:]):  # the hand keeps its pose relative to the moved part
        q = np.array([goal + (goal - start) * 0.5 * (k + 1) / 10])
        rel = np.linalg.inv(obj.part_pose(part, q)) @ wrist_pose(row[:6])
        rel0 = np.linalg.inv(obj.part_pose(part, np.array([goal]))) @ wrist_pose(ref[-1, :6])
        np.testing.assert_allclose(rel, rel0, atol=1e-9)
    assert np.linalg.norm(out[-1, :3] - ref[-1, :3]) > 0.01  # it moved on by 0.3 rad
    # A long reference: the tail goes no faster than the reference's pace, (goal - start) / R
    # per step, so 0.5 of the motion after 100 rows takes 50 steps, to the same end.
    long_ref = np.repeat(ref[-1:], 100, axis=0)
    slow = overshoot_tail(u, long_ref, 0, start, goal, span=0.5, steps=10)
    assert slow.shape == (150, ref.shape[1])
    np.testing.assert_allclose(slow[-1], out[-1], atol=1e-12)
    step = np.abs(np.diff(slow[99:, :3], axis=0)).max()
    assert step < np.abs(np.diff(out[6:, :3], axis=0)).max() / 4
    # Closing onto the lower limit: the hand presses on past the stop (the part stays there).
    shut = overshoot_tail(u, ref, 0, 1.0, float(lo), span=0.2, steps=5)
    q = np.array([float(lo) - 0.2])
    rel = np.linalg.inv(obj.part_pose(part, q)) @ wrist_pose(shut[-1, :6])
    rel0 = np.linalg.inv(obj.part_pose(part, np.array([lo]))) @ wrist_pose(ref[-1, :6])
    np.testing.assert_allclose(rel, rel0, atol=1e-9)
    assert np.linalg.norm(shut[-1, :3] - ref[-1, :3]) > 0.005
    np.testing.assert_array_equal(overshoot_tail(u, ref, 0, start, goal, span=0.0), ref)
    with pytest.raises(InvalidArgumentError, match="span"):
        overshoot_tail(u, ref, 0, start, goal, span=-1.0)
    with pytest.raises(InvalidArgumentError, match="overshoot"):
        DemoBuildConfig(data="d", out="o", overshoot=-0.5)
    assert hi > goal
    env.close()


def test_wrist_values_at_gimbal_lock_keep_the_reference_rz():
    import warnings

    from robots.shadow.wrist_pose import wrist_pose, wrist_values

    for ry in (np.pi / 2, -np.pi / 2):
        w = np.array([0.1, 0.0, 0.2, 0.4, ry, -0.7])
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no scipy gimbal-lock warning reaches the user
            out = wrist_values(wrist_pose(w), w)
        np.testing.assert_allclose(out, w, atol=1e-6)
        np.testing.assert_allclose(wrist_pose(out), wrist_pose(w), atol=1e-9)


def test_press_offsets_press_each_contact_by_the_depth_with_its_own_finger(scissors):
    """``press_offsets``: each contacting finger's own joints move the contact point ``depth``
    into the surface along the normal (first order); nothing else moves."""
    _, rec = scissors
    rt = ObjectRetargeters().get("scissors", int(rec["instance"]), str(rec["variant"]), "object")
    terms = rt.object_terms
    names = [s[0] for s in SEGMENTS]
    segments = np.array([names.index("thumb_distal"), names.index("index_distal")])
    nv = terms._finger_mask.shape[1]
    rng = np.random.default_rng(0)
    jac = rng.standard_normal((3 * len(segments), nv))  # wrist columns too: not moved
    for i, s in enumerate(segments):  # a point of a finger moves with that finger only
        others = np.setdiff1d(np.arange(6, nv), terms.finger_dofs[s])
        jac[3 * i : 3 * i + 3, others] = 0.0
    normals = rng.standard_normal((len(segments), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    dq = terms.press_offsets(jac, normals, segments, 0.004)
    moved = np.flatnonzero(dq)
    assert set(moved) == set(np.concatenate([terms.finger_dofs[s] for s in segments]))
    for i in range(len(segments)):
        assert normals[i] @ jac[3 * i : 3 * i + 3] @ dq == pytest.approx(-0.004)
    assert not terms.press_offsets(jac[:0], normals[:0], segments[:0], 0.004).any()


def test_the_contact_task_keeps_its_last_jacobians_for_the_press(scissors):
    """The press reuses the contact task's Jacobians of the frame's last IK step: they are the
    active contacts' own at that configuration, and new contacts forget them."""
    _, rec = scissors
    rt = ObjectRetargeters().get("scissors", int(rec["instance"]), str(rec["variant"]), "object")
    task, conf = rt.contact_task, rt.configuration
    active = np.zeros(len(task.bodies), dtype=bool)
    active[[1, 4]] = True
    task.set_contacts(conf.data.xpos[task.bodies] + 0.01, active)
    assert task.last_jacobians is None
    jac, _, _ = task.compute_qp_residual(conf)
    idx, last = task.last_jacobians
    np.testing.assert_array_equal(idx, [1, 4])
    np.testing.assert_array_equal(last, task.jacobians(conf, idx))
    assert last.shape == (6, conf.model.nv) and np.abs(last).max() > 0
    task.set_contacts(conf.data.xpos[task.bodies], active)
    assert task.last_jacobians is None


def test_hole_hook_puts_the_index_inside_the_ring_against_its_leading_wall(scissors):
    from robots.retarget.hole_hook import FLOOR_CLEARANCE, HOLE_MARGIN, HOOK_SEGMENT, hooked_plan

    _, rec = scissors
    assert "ring" in str(rec["grasp_region"])  # the fixture's sequence is a finger-ring pinch
    rt = ObjectRetargeters().get("scissors", int(rec["instance"]), str(rec["variant"]), "object")
    terms = rt.object_terms
    q = np.asarray(rec["object_q"], dtype=np.float64)
    kp = mano_keypoints(*_mano(rec))
    part = terms.moved_part(q)
    poses = terms.part_poses(part, q)
    plan = terms.contact_plan(kp, poses, part)
    hooked = hooked_plan(terms, plan, kp, q, poses, part)
    s, r = HOOK_SEGMENT, terms.robot_radius[HOOK_SEGMENT]
    assert hooked.active[:, s].all()
    target = hooked.target_local[0, s]
    np.testing.assert_allclose(hooked.target_local[:, s], target[None].repeat(len(q), 0))
    # Inside the hole (the ring lies in the part's xy plane): the fingertip's radius plus the
    # margin from the wall, in plane, clear of the part, above the floor.
    c = next(g for g in rt.obj.grasp_regions if g.name == str(rec["grasp_region"])).center
    hole = terms._sdf_local(part, np.asarray(c)[None])[0]
    assert np.linalg.norm((target - c)[:2]) == pytest.approx(hole - r - HOLE_MARGIN, abs=1e-6)
    assert terms._sdf_local(part, target[None])[0] > r
    assert poses[0][2, :3] @ target + poses[0][2, 3] >= r + FLOOR_CLEARANCE - 1e-9
    # The wall it presses on is the one the ring moves toward.
    sign = np.sign(q[-1] - q[0])[np.argmax(np.abs(q[-1] - q[0]))]
    q1 = q[:1] + 0.01 * sign
    moved = (terms.part_poses(part, q1)[0] @ np.r_[c, 1.0])[:3] - (poses[0] @ np.r_[c, 1.0])[:3]
    assert float((poses[0][:3, :3] @ -hooked.normal_local[0, s]) @ moved) > 0
    others = np.arange(len(SEGMENTS)) != s
    np.testing.assert_array_equal(hooked.active[:, others], plan.active[:, others])
    np.testing.assert_array_equal(hooked.target_local[:, others], plan.target_local[:, others])
    # No hole near the human's fingertips (the hand far off): the plan is kept.
    far = kp + np.array([0.5, 0.0, 0.0])
    assert hooked_plan(terms, plan, far, q, poses, part) is plan
    # Retargeted with it, the index fingertip ends inside the ring's hole at the first frame.
    hook_rt = object_retargeter(
        "scissors", int(rec["instance"]), str(rec["variant"]),
        RetargetConfig(scale=1.0, mode="object", hole_hook=True, contact_weight=30.0,
                       carry_to_start=False),
    )  # fmt: skip
    res = BoundRetargeter(hook_rt, q).retarget_mano(*_mano(rec))
    m, d = hook_rt.model, mujoco.MjData(hook_rt.model)
    d.qpos[joint_qpos_adr(m, res.joint_names)] = res.qpos[0]
    d.qpos[joint_qpos_adr(m, [f"obj/{j.name}" for j in hook_rt.obj.joints])] = q[0]
    mujoco.mj_kinematics(m, d)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, hook_rt.names.prefix + SEGMENTS[s][5])
    inv = np.linalg.inv(poses[0])
    tip_local = inv[:3, :3] @ d.geom_xpos[g] + inv[:3, 3]
    assert np.linalg.norm((tip_local - c)[:2]) < hole  # within the hole's radius, in plane
