"""Retargeting inputs and outputs: files, MANO-like parameters, the result format, the CLI."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from shared_data import REAL_HAND, require

from haoi_envs.errors import OutputPathError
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
    args = _parser().parse_args(
        ["retarget", str(src), str(out), "--config", str(config), "--overwrite"]
    )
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


def _retarget(*argv: str) -> int:
    args = _parser().parse_args(["retarget", *argv])
    return args.func(args)


def test_cli_never_writes_over_its_input_or_an_existing_result(tmp_path, flat_hand, capsys):
    src = tmp_path / "in.npy"
    np.save(src, flat_hand)
    before = src.read_bytes()
    for argv in ([str(src), str(src)], [str(src), str(tmp_path / "." / "in.npy"), "--overwrite"]):
        with pytest.raises(OutputPathError, match="is also an input"):
            _retarget(*argv, "--scale", "1.0")
    assert src.read_bytes() == before
    config = tmp_path / "cfg.json"
    config.write_text(RetargetConfig(max_iters=2).to_json())
    with pytest.raises(OutputPathError, match="is also an input"):
        _retarget(str(src), str(config), "--config", str(config), "--overwrite")
    out = tmp_path / "out.npz"
    out.write_bytes(b"an earlier result")
    with pytest.raises(OutputPathError, match="already exists; pass --overwrite"):
        _retarget(str(src), str(out), "--scale", "1.0")
    assert out.read_bytes() == b"an earlier result"
    with pytest.raises(SystemExit):
        _parser().parse_args(["retarget", "--help"])
    assert "--overwrite" in capsys.readouterr().out


def test_an_output_under_a_regular_file_is_a_clear_error(tmp_path, retargeter, flat_hand):
    src = tmp_path / "in.npy"
    np.save(src, flat_hand)
    plain = tmp_path / "plain.txt"
    plain.write_text("not a folder")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        _retarget(str(src), str(plain / "out.npz"), "--scale", "1.0")
    result = retargeter.retarget(flat_hand[:1])
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        result.save(plain / "sub" / "out.npz")


def test_saved_results_follow_the_umask(tmp_path, retargeter, flat_hand):
    import os

    old = os.umask(0o022)
    try:
        path = retargeter.retarget(flat_hand[:1]).save(tmp_path / "res.npz")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize("factor, unit", [(1000.0, "millimetres"), (100.0, "centimetres")])
def test_keypoints_in_another_unit_are_refused(tmp_path, flat_hand, factor, unit):
    np.save(tmp_path / "kp.npy", flat_hand * factor)
    with pytest.raises(RetargetInputError, match=f"look like {unit}: divide by {factor:g}"):
        load_input(tmp_path / "kp.npy")
    far = flat_hand + np.array([300.0, 0.0, 0.0])  # metre-sized hand, millimetre positions
    with pytest.raises(RetargetInputError, match="look like millimetres"):
        check_keypoints(far)


def test_a_file_of_another_type_is_a_clear_error(tmp_path, flat_hand):
    txt = tmp_path / "kp.npy"
    np.savetxt(txt, flat_hand.reshape(-1, 3))
    with pytest.raises(RetargetInputError, match=r"is not a NumPy \.npy array: it starts with the "
                       "text") as info:  # fmt: skip
        load_input(txt)
    assert "pickled" not in str(info.value)
    np.save(tmp_path / "arr.npy", flat_hand)
    (tmp_path / "arr.npz").write_bytes((tmp_path / "arr.npy").read_bytes())
    with pytest.raises(RetargetInputError, match=r"not a NumPy \.npz archive.*numpy\.savez"):
        load_input(tmp_path / "arr.npz")
    (tmp_path / "empty.npy").write_bytes(b"")
    with pytest.raises(RetargetInputError, match="it is empty"):
        load_input(tmp_path / "empty.npy")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A tiny HAOI-Lang dataset (physics-free fake sequences of 2 to 4 frames)."""
    from haoi_envs.data.build import BuildConfig, build_dataset

    out = tmp_path_factory.mktemp("haoi_lang")
    cfg = BuildConfig(out=str(out), categories=("box",), instances_per_category=3,
                      grasps_per_instance=2, frames=4, seed=1,
                      generator="test_data_fakes:fake_generator")  # fmt: skip
    build_dataset(cfg, progress=False)
    return out


def test_cli_retargets_a_dataset_sequence_or_an_npz_with_its_keys(dataset, tmp_path, capsys):
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.data.errors import DatasetError
    from haoi_envs.errors import InvalidArgumentError

    rec = HaoiLangDataset(dataset, split="val", verify=False).record(-1)
    out = tmp_path / "a.npz"
    assert _retarget(str(dataset), "--index", "-1", "--split", "val", str(out), "--scale", "1") == 0
    printed = capsys.readouterr().out
    assert rec.caption in printed and f"box {rec.instance}" in printed
    result = RetargetResult.load(out)
    kp = mano_keypoints(rec.hand_rot, rec.hand_pose, rec.hand_trans, rec.hand_shape)
    expected = Retargeter(RetargetConfig(scale=1.0)).retarget(kp)
    np.testing.assert_allclose(result.qpos, expected.qpos, atol=1e-9)
    assert result.input_frame == "world"  # the dataset's object frame, z up
    # An .npz of the dataset's MANO-like keys reads the same.
    seq = tmp_path / "seq.npz"
    np.savez(seq, hand_rot=rec.hand_rot, hand_pose=rec.hand_pose, hand_trans=rec.hand_trans,
             hand_shape=rec.hand_shape)  # fmt: skip
    kp2, kind = load_input(seq)
    assert kind == "mano"
    np.testing.assert_allclose(kp2, kp, atol=1e-12)
    assert _retarget(str(dataset), str(tmp_path / "first.npz"), "--scale", "1") == 0  # index 0
    capsys.readouterr()
    with pytest.raises(RetargetInputError, match=r"--index 99 is out of range: the val split .* "
                       r"holds \d+ sequences"):  # fmt: skip
        _retarget(str(dataset), "--index", "99", "--split", "val", str(tmp_path / "b.npz"))
    with pytest.raises(InvalidArgumentError, match="--index chooses a sequence of a dataset"):
        _retarget(str(seq), "--index", "0", str(tmp_path / "b.npz"))
    with pytest.raises(DatasetError, match="not a HAOI-Lang dataset"):
        _retarget(str(tmp_path), "--index", "0", str(tmp_path / "b.npz"))
    with pytest.raises(OutputPathError):  # a shard of the dataset is an input
        shard = next(dataset.rglob("*.h5"))
        _retarget(str(dataset), str(shard), "--overwrite")
