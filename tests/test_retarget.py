"""Retargeting to the ShadowHand: accuracy on reachable and real targets, bad input, scenes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from shared_data import REAL_HAND, require

from haoi_envs.errors import HaoiError, InvalidArgumentError, InvalidChoiceError
from haoi_envs.mjcf import OBJECT_CONAFFINITY, OBJECT_CONTYPE, MjcfFragment
from robots.retarget import RetargetConfig, Retargeter, RetargetInputError
from robots.retarget.frames import CAMERA_TO_WORLD, to_world
from robots.retarget.scale import bone_lengths, calibrate_scale
from robots.retarget.wrist_frame import wrist_frame
from robots.shadow.model import build_shadow_scene
from robots.shadow.wrist_pose import euler_xyz, rotation_xyz


@pytest.fixture(scope="module")
def retargeter():
    return Retargeter(RetargetConfig(scale=1.0))


def _random_smooth_qpos(rt: Retargeter, frames: int, seed: int) -> np.ndarray:
    """(T, 30) smooth joint trajectory inside the joint limits and the coupling tendons."""
    rng = np.random.default_rng(seed)
    m = rt.model
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in rt.names.joint_names]
    lo, hi = m.jnt_range[jid].T.copy()
    lo[:6], hi[:6] = [-0.1, -0.1, 0.2, -0.4, -0.4, -0.4], [0.1, 0.1, 0.4, 0.4, 0.4, 0.4]
    t = np.linspace(0, 1, frames)[:, None]
    a, b = rng.uniform(0.15, 0.6, (2, 30))
    frac = a + (b - a) * (3 * t**2 - 2 * t**3)  # smoothstep between two random poses
    q = lo + frac * (hi - lo)
    names = list(rt.names.joint_names)
    for f in ("FF", "MF", "RF", "LF"):  # distal follows middle through the tendon
        j1, j0 = names.index(f"shadow/{f}J1"), names.index(f"shadow/{f}J0")
        q[:, j0] = np.clip(0.00805 / 0.00705 * q[:, j1], 0, 1.571)
    return q


def _fk(rt: Retargeter, qpos: np.ndarray) -> np.ndarray:
    return rt.keypoints_of(qpos)


def test_config_json_round_trip_and_refusals():
    cfg = RetargetConfig(input_frame="camera", scale=1.2, placement=(0.1, 0.0, 0.4), max_iters=2)
    back = RetargetConfig.from_json(cfg.to_json())
    assert back == cfg and isinstance(back.placement, tuple)
    with pytest.raises(InvalidChoiceError, match="Did you mean 'camera'"):
        RetargetConfig(input_frame="camra")
    with pytest.raises(InvalidArgumentError, match="weight_tips"):
        RetargetConfig(weight_tips=-1.0)
    with pytest.raises(InvalidArgumentError, match="scale"):
        RetargetConfig(scale=0.0)
    with pytest.raises(InvalidArgumentError, match="unknown RetargetConfig field"):
        RetargetConfig.from_dict({"max_iter": 3})
    with pytest.raises(InvalidArgumentError, match="max_iters"):
        RetargetConfig(max_iters=0)


def test_wrist_frame_and_euler_angles(retargeter):
    rng = np.random.default_rng(0)
    for _ in range(5):
        ang = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        r = rotation_xyz(ang)
        np.testing.assert_allclose(euler_xyz(r), ang, atol=1e-9)
        rotated = retargeter.rest_keypoints @ r.T
        np.testing.assert_allclose(
            wrist_frame(rotated), r @ wrist_frame(retargeter.rest_keypoints), atol=1e-9
        )
    frame = wrist_frame(retargeter.rest_keypoints)
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    assert frame[1, 1] > 0.99  # y toward the thumb: the world y of the flat hand
    assert np.isnan(wrist_frame(np.zeros((21, 3)))).all()  # degenerate


def test_frames_to_world():
    rng = np.random.default_rng(1)
    world = rng.normal(size=(4, 21, 3))
    camera = world @ CAMERA_TO_WORLD  # inverse rotation
    back = to_world(camera, "camera", (0.0, 0.0, 0.3))
    np.testing.assert_allclose(back[:, 0].mean(0), [0, 0, 0.3], atol=1e-12)
    np.testing.assert_allclose(back - back[:, :1], world - world[:, :1], atol=1e-12)
    # camera z (forward) is world x, camera y (down) is world -z
    np.testing.assert_allclose(CAMERA_TO_WORLD @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(CAMERA_TO_WORLD @ [0, 1, 0], [0, 0, -1])
    np.testing.assert_allclose(
        to_world(world, "wrist", (1, 2, 3)), world + np.array([1.0, 2.0, 3.0])
    )
    np.testing.assert_allclose(to_world(world, "world", (1, 2, 3)), world)
    with pytest.raises(InvalidChoiceError):
        to_world(world, "hand", (0, 0, 0))


def test_scale_calibration(retargeter):
    rest = retargeter.rest_keypoints
    human = (rest - rest[0]) / 1.25
    assert calibrate_scale(human[None].repeat(3, 0), rest) == pytest.approx(1.25)
    assert bone_lengths(rest).shape == (20,)
    with pytest.raises(RetargetInputError, match="scale"):
        calibrate_scale(np.full((2, 21, 3), np.nan), rest)


def test_reachable_targets_are_matched(retargeter):
    qpos = _random_smooth_qpos(retargeter, 25, seed=3)
    targets = _fk(retargeter, qpos)
    result = retargeter.retarget(targets)
    assert result.scale == 1.0 and not result.held.any()
    assert result.keypoint_error.mean() < 5e-4
    assert result.keypoint_error.max() < 3e-3
    np.testing.assert_allclose(result.robot_keypoints, targets, atol=3e-3)


def test_fitted_scale_recovers_the_true_scale(retargeter):
    targets = _fk(retargeter, _random_smooth_qpos(retargeter, 12, seed=7))
    human = targets[:, :1] + (targets - targets[:, :1]) / 1.2  # a hand 1/1.2 the Shadow's size
    for method in ("bones", "fit"):
        rt = Retargeter(RetargetConfig(scale_method=method, fit_frames=6))
        result = rt.retarget(human)
        assert result.scale == pytest.approx(1.2, rel=0.02), method
        assert result.keypoint_error.mean() < 1e-3


def test_streaming_matches_the_sequence_call(retargeter):
    targets = _fk(retargeter, _random_smooth_qpos(retargeter, 6, seed=4))
    seq = retargeter.retarget(targets)
    retargeter.reset()
    steps = [retargeter.step(t) for t in targets]
    np.testing.assert_allclose(np.array([s.qpos for s in steps]), seq.qpos, atol=1e-9)


def test_invalid_frames_are_held_and_flagged(retargeter):
    targets = _fk(retargeter, _random_smooth_qpos(retargeter, 8, seed=5))
    targets[0, 3] = np.nan  # leading invalid frame: backfilled with the first solution
    targets[4] = np.nan
    targets[5, 7, 1] = np.inf
    result = retargeter.retarget(targets)
    np.testing.assert_array_equal(result.invalid, [1, 0, 0, 0, 1, 1, 0, 0])
    np.testing.assert_array_equal(result.held, result.invalid)
    np.testing.assert_allclose(result.qpos[4], result.qpos[3])
    np.testing.assert_allclose(result.qpos[5], result.qpos[3])
    np.testing.assert_allclose(result.qpos[0], result.qpos[1])
    assert np.isnan(result.keypoint_error[[0, 4, 5]]).all()
    assert np.isfinite(result.keypoint_error[[1, 2, 3, 6, 7]]).all()
    assert result.keypoint_error[[6, 7]].mean() < 3e-3  # recovers after the gap
    with pytest.raises(RetargetInputError, match="no frame"):
        retargeter.retarget(np.full((3, 21, 3), np.nan))


@pytest.mark.parametrize(
    "bad",
    [np.zeros((5, 20, 3)), np.zeros((5, 21)), np.zeros((0, 21, 3)), np.array([["a"] * 3] * 21)],
)
def test_wrong_shapes_are_refused(retargeter, bad):
    with pytest.raises(RetargetInputError) as info:
        retargeter.retarget(bad)
    assert isinstance(info.value, HaoiError)
    assert "21, 3" in str(info.value) or "empty" in str(info.value) or "dtype" in str(info.value)


def test_unreachable_targets_stay_bounded(retargeter):
    targets = _fk(retargeter, _random_smooth_qpos(retargeter, 10, seed=6))
    far = targets.copy()
    far[3:, 8] += [1.0, 0.0, 0.0]  # the index tip 1 m away from the hand
    far[6:, 4] += [0.0, 0.0, -3.0]  # and the thumb tip 3 m below
    result = retargeter.retarget(far)
    assert not result.held.any() and np.isfinite(result.qpos).all()
    m = retargeter.model
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in retargeter.names.joint_names]
    lo, hi = m.jnt_range[jid].T
    lim = m.jnt_limited[jid].astype(bool)
    q = result.qpos[:, lim]
    assert np.all(q >= lo[lim] - 1e-3) and np.all(q <= hi[lim] + 1e-3)
    steps = np.abs(np.diff(result.qpos[:, 6:], axis=0)).max()
    assert steps < 1.0  # no jump toward the unreachable targets
    others = np.delete(np.arange(21), [4, 8])
    assert result.keypoint_error[:, others].mean() < 0.01  # the rest of the hand still fits
    assert result.keypoint_error.max() < 3.1


def test_real_sequence_error_is_moderate():
    keypoints = np.load(require(REAL_HAND))[:40]
    result = Retargeter(RetargetConfig(input_frame="camera")).retarget(keypoints)
    assert 1.0 < result.scale < 1.4
    groups = result.group_errors()
    assert groups["all"]["mean"] < 8e-3 and groups["all"]["max"] < 3e-2
    assert groups["tips"]["mean"] < 8e-3
    assert np.abs(np.diff(result.qpos[:, 6:], axis=0)).max() < 1.0


def test_collision_avoidance_with_an_object():
    box = MjcfFragment(worldbody=(
        '<body name="obj/box" pos="0.15 0 0.2">'
        '<joint name="obj/slide" type="slide" axis="0 0 1" range="-0.1 0.1"/>'
        '<geom name="obj/box_geom" type="box" size="0.1 0.1 0.02" '
        f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/></body>'
    ))  # fmt: skip
    model, names = build_shadow_scene([box])
    rt = Retargeter(
        RetargetConfig(scale=1.0, collision_min_distance=0.002), model=model, names=names
    )
    free = Retargeter(RetargetConfig(scale=1.0))
    # A flat hand whose palm lies 5 cm above the box top and whose targets sink 4 cm into it.
    rest = free.rest_keypoints
    frames = np.linspace(0.0, 0.09, 12)
    targets = np.array([rest + np.array([0.0, 0.0, 0.27 - dz]) for dz in frames])
    result = rt.retarget(targets)
    data = mujoco.MjData(model)
    box_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obj/box_geom")
    hand = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in names.collision_geom_names
    ]
    slide = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "obj/slide")]
    assert abs(rt.configuration.data.qpos[slide]) < 1e-9  # the object's dof is frozen
    dmin = []
    for q in result.qpos:
        data.qpos[rt._qadr] = q
        mujoco.mj_forward(model, data)
        fromto = np.zeros(6)
        dmin.append(min(mujoco.mj_geomDistance(model, data, g, box_id, 0.05, fromto) for g in hand))
    assert min(dmin) > -1e-3  # no penetration beyond 1 mm
    assert result.keypoint_error[-1].mean() > 0.02  # the targets were inside the box
    unconstrained = free.retarget(targets)
    assert unconstrained.keypoint_error[-1].mean() < 3e-3
