"""Retargeting inputs and outputs: files, MANO-like parameters, the result format, the CLI."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from shared_data import REAL_HAND, require

from robots.cli import register
from robots.retarget import RetargetConfig, Retargeter, RetargetInputError, RetargetResult
from robots.retarget.inputs import check_keypoints, load_input, mano_keypoints


@pytest.fixture(scope="module")
def retargeter():
    return Retargeter(RetargetConfig(scale=1.0))


@pytest.fixture(scope="module")
def flat_hand(retargeter):
    """(5, 21, 3) world keypoints: the Shadow's own flat hand drifting along +x."""
    rest = retargeter.rest_keypoints
    return np.array([rest + np.array([0.01 * t, 0.0, 0.3]) for t in range(5)])


def _parser():
    parser = argparse.ArgumentParser(prog="haoi")
    register(parser.add_subparsers(dest="command"))
    return parser


def test_result_round_trip(tmp_path, retargeter, flat_hand):
    result = retargeter.retarget(flat_hand)
    assert result.qpos.shape == (5, 30) and result.ctrl.shape == (5, 26)
    assert result.keypoint_error.shape == (5, 21) and result.robot_keypoints.shape == (5, 21, 3)
    assert result.joint_names == retargeter.names.joint_names
    path = result.save(tmp_path / "sub" / "res.npz")
    assert sorted(p.name for p in path.parent.iterdir()) == ["res.npz"]  # no temp file left
    back = RetargetResult.load(path)
    for field in RetargetResult.__dataclass_fields__:
        a, b = getattr(result, field), getattr(back, field)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype, field
        else:
            assert a == b, field
    assert RetargetConfig.from_json(back.config_json) == retargeter.config
    result.save(path)  # overwriting works


def test_ctrl_follows_the_joints(retargeter, flat_hand):
    result = retargeter.retarget(flat_hand)
    act = {n: i for i, n in enumerate(result.actuator_names)}
    jnt = {n: i for i, n in enumerate(result.joint_names)}
    for name in ("shadow/wrist_tx", "shadow/wrist_rz", "shadow/FFJ2", "shadow/THJ0"):
        np.testing.assert_allclose(
            result.ctrl[:, act[f"shadow/A_{name[7:]}"]], result.qpos[:, jnt[name]], atol=1e-12
        )
    np.testing.assert_allclose(
        result.ctrl[:, act["shadow/A_wrist_tx"]], 0.01 * np.arange(5), atol=1e-3
    )


def test_load_errors(tmp_path):
    with pytest.raises(RetargetInputError, match="does not exist"):
        RetargetResult.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", qpos=np.zeros((2, 30)))
    with pytest.raises(RetargetInputError, match="missing key"):
        RetargetResult.load(tmp_path / "other.npz")


def test_input_files(tmp_path, flat_hand):
    np.save(tmp_path / "a.npy", flat_hand.astype(np.float32))
    kp, kind = load_input(tmp_path / "a.npy")
    assert kind == "keypoints" and kp.dtype == np.float64 and kp.shape == (5, 21, 3)
    valid = np.ones((5, 21), bool)
    valid[2, 4] = False
    np.savez(tmp_path / "b.npz", keypoints=flat_hand, valid=valid)
    kp, _ = load_input(tmp_path / "b.npz")
    assert np.isnan(kp[2, 4]).all() and np.isfinite(np.delete(kp, 2, axis=0)).all()
    np.savez(tmp_path / "c.npz", something=flat_hand)
    with pytest.raises(RetargetInputError, match="'keypoints'"):
        load_input(tmp_path / "c.npz")
    with pytest.raises(RetargetInputError, match="unknown file type"):
        load_input(tmp_path / "a.txt")
    with pytest.raises(RetargetInputError, match="does not exist"):
        load_input(tmp_path / "nothing.npy")
    np.savez(tmp_path / "d.npz", keypoints=flat_hand, valid=np.ones(4, bool))
    with pytest.raises(RetargetInputError, match="valid"):
        load_input(tmp_path / "d.npz")
    assert check_keypoints(flat_hand[0]).shape == (1, 21, 3)


def test_mano_parameter_input(tmp_path):
    hand = pytest.importorskip("haoi_envs.hand", reason="the MANO-like hand is not available")
    rng = np.random.default_rng(0)
    frames = 6
    rot = np.tile([0.0, 0.0, 0.3], (frames, 1))
    pose = np.linspace(0, 1, frames)[:, None] * rng.uniform(0.0, 0.3, 45)
    trans = np.tile([0.0, 0.0, 0.3], (frames, 1))
    shape = np.zeros(10)
    expected = hand.forward_numpy(rot, pose, trans, shape)["keypoints"]
    kp = mano_keypoints(rot, pose, trans, shape)
    np.testing.assert_allclose(kp, expected, atol=1e-9)
    np.testing.assert_allclose(kp[:, 0], trans, atol=1e-9)  # wrist keypoint == trans
    np.savez(tmp_path / "mano.npz", rot=rot, pose=pose, trans=trans, shape=shape)
    result = Retargeter(RetargetConfig()).retarget_file(tmp_path / "mano.npz")
    assert result.num_frames == frames and not result.held.any()
    assert result.valid_errors().mean() < 0.012
    with pytest.raises(RetargetInputError, match="pose"):
        mano_keypoints(rot, pose[:, :40], trans)
    bad = pose.copy()
    bad[2, 0] = np.nan
    assert np.isnan(mano_keypoints(rot, bad, trans)[2]).all()


def test_cli_retarget(tmp_path, flat_hand, capsys):
    src = tmp_path / "in.npy"
    np.save(src, flat_hand)
    out = tmp_path / "out.npz"
    args = _parser().parse_args(
        ["retarget", str(src), str(out), "--frame", "world", "--scale", "1.0"]
    )
    assert args.func(args) == 0
    text = capsys.readouterr().out
    for group in ("wrist", "knuckles", "middle_joints", "distal_joints", "tips", "all"):
        assert group in text
    result = RetargetResult.load(out)
    assert result.scale == 1.0 and result.input_frame == "world"
    assert result.valid_errors().mean() < 1e-3
    config = tmp_path / "cfg.json"
    config.write_text(RetargetConfig(max_iters=2, input_frame="wrist").to_json())
    args = _parser().parse_args(["retarget", str(src), str(out), "--config", str(config)])
    assert args.func(args) == 0
    assert RetargetResult.load(out).input_frame == "wrist"
    with pytest.raises(SystemExit):
        _parser().parse_args(["retarget", str(src), str(out), "--frame", "hand"])


def test_cli_on_the_real_sequence(tmp_path, capsys):
    args = _parser().parse_args(
        ["retarget", str(require(REAL_HAND)), str(tmp_path / "r.npz"), "--frame", "camera"]
    )
    assert args.func(args) == 0
    result = RetargetResult.load(tmp_path / "r.npz")
    assert result.num_frames == 122 and result.input_frame == "camera"
    assert result.valid_errors().mean() < 8e-3
