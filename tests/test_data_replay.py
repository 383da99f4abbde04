"""A small real build (physics generator), then the reader's point clouds and ``data show``."""

from __future__ import annotations

import argparse

import imageio.v3 as iio
import numpy as np
import pytest

from haoi_envs.data.build import BuildConfig, build_dataset
from haoi_envs.data.cli import register
from haoi_envs.data.dataset import HaoiLangDataset
from haoi_envs.data.replay import caption_band_height, draw_caption, replay_frames, write_video
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("real")
    cfg = BuildConfig(out=str(out), categories=("laptop",), instances_per_category=1,
                      grasps_per_instance=4, frames=16, seed=1)  # fmt: skip
    m = build_dataset(cfg, progress=False)
    assert m.stats["laptop"]["sequences"] >= 2
    return out


def _run(argv):
    parser = argparse.ArgumentParser(prog="haoi")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_real_build_records_physics_sequences(root):
    ds = HaoiLangDataset(root, split=None)
    for i in range(len(ds)):
        rec = ds.record(i)
        assert rec.num_frames == 16 and rec.category == "laptop"
        assert rec.penetration.max() < 0.002 and (rec.contacts >= 1).mean() > 0.8
        moved = rec.object_q[-1, rec.joint] - rec.object_q[0, rec.joint]
        assert (moved > 0) == (rec.task == "open")


def test_point_cloud_follows_the_frame_joint_state(root):
    ds = HaoiLangDataset(root, split=None)
    rec = ds.record(0)
    a = ds.point_cloud(0, 0, n=256)
    b = ds.point_cloud(0, -1, n=256)
    assert a.points.shape == (256, 3) and a.part_id.shape == (256,)
    obj = ds.object(0)
    expect = obj.sample_point_cloud(n=256, q=rec.object_q[-1].astype(np.float64), seed=0)
    np.testing.assert_allclose(b.points, expect.points, atol=1e-6)
    moved = obj.part_index(rec.grasp_part)
    on = a.part_id == moved
    assert np.abs(a.points[on] - b.points[on]).max() > 0.05  # the moved part moved
    np.testing.assert_allclose(a.points[~on], b.points[~on], atol=1e-9)  # the base did not
    with pytest.raises(InvalidArgumentError, match="frame"):
        ds.point_cloud(0, 16)


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_show_renders_the_sequence_with_its_caption(root, tmp_path, capsys, ext):
    out = tmp_path / f"seq{ext}"
    assert _run(["data", "show", "--data", str(root), "--index", "0", "--out", str(out), "--size",
                 "128"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    rec = HaoiLangDataset(root, split=None).record(0)
    assert rec.caption in printed and str(out) in printed
    frames = iio.imread(out, index=None)
    band = caption_band_height(128, rec.caption, rec.instruction)
    height = 128 + band + (-(128 + band) % 8)  # the square scene (--size), then the caption band
    if ext == ".mp4":
        assert frames.shape[:3] == (16, height, 128)
    else:  # Pillow merges identical consecutive GIF frames
        assert 1 <= frames.shape[0] <= 16 and frames.shape[1:3] == (height, 128)


def test_caption_band_is_added_below_the_frames_not_over_them():
    frames = np.full((2, 96, 128, 3), 200, np.uint8)
    out = draw_caption(frames, "The hand opens the lid.", "Please open the lid.")
    band = caption_band_height(128, "The hand opens the lid.", "Please open the lid.")
    assert out.shape == (2, 96 + band, 128, 3) and band > 20
    np.testing.assert_array_equal(out[:, :96], frames)  # the whole frame is untouched
    text = out[:, 96:].astype(int)
    assert text.max() > 150 and np.median(text) < 10  # light text on a black band
    above = draw_caption(frames, "The hand opens the lid.", where="above", lines=4)
    assert above.shape[1] == 96 + caption_band_height(128, "x", lines=4)
    np.testing.assert_array_equal(above[:, -96:], frames)
    over = draw_caption(frames, "The hand opens the lid.", where="over")
    assert over.shape == frames.shape and np.abs(over[:, -10:].astype(int) - 200).max() > 50
    with pytest.raises(InvalidChoiceError, match="'below', 'above', 'over'"):
        draw_caption(frames, "x", where="top")


def test_replay_frames_leave_the_scene_uncovered(root):
    rec = HaoiLangDataset(root, split=None).record(0)
    out = replay_frames(rec, width=160, height=240)
    band = caption_band_height(160, rec.caption, rec.instruction)
    assert out.shape == (16, 240, 160, 3) and 0 < band <= 120
    scene = replay_frames(rec, width=160, height=240 - band, caption=False)
    np.testing.assert_array_equal(out[:, : 240 - band], scene)


def test_bad_video_paths_and_indices(root, tmp_path):
    with pytest.raises(InvalidChoiceError, match="video extension"):
        write_video(tmp_path / "x.avi", np.zeros((2, 8, 8, 3), np.uint8))
    with pytest.raises(InvalidArgumentError, match="out of range"):
        _run(["data", "show", str(root), "--index", "999", "--out", str(tmp_path / "a.gif")])


def test_replay_frames_shape(root):
    rec = HaoiLangDataset(root, split=None).record(0)
    frames = replay_frames(rec, width=64, caption=False)
    assert frames.shape == (16, 48, 64, 3) and frames.dtype == np.uint8
    assert frames.std() > 1.0  # not a blank image
