"""Replay of retargeted sequences: videos and physics replays."""

from __future__ import annotations

import numpy as np
import pytest

from haoi_envs.hand import forward_numpy
from haoi_envs.objects import make_object
from robots.replay import physics_replay, render_retargeted, write_video
from robots.retarget import Retargeter


@pytest.fixture(scope="module")
def retargeted():
    """A short MANO-like motion above a laptop, retargeted to the ShadowHand (object frame)."""
    T = 8
    rot = np.tile([np.pi, 0.0, 0.0], (T, 1))  # palm down
    pose = np.zeros((T, 45))
    pose[:, 1::3] = np.linspace(0.0, 0.5, T)[:, None] * (np.arange(15) % 3 == 0)
    trans = np.stack([np.linspace(0.25, 0.3, T), np.zeros(T), np.full(T, 0.12)], 1)
    kp = forward_numpy(rot, pose, trans)["keypoints"]
    return Retargeter().retarget(kp, input_frame="world")


def test_render_gif_with_object(tmp_path, retargeted):
    import imageio.v2 as imageio

    obj = make_object("laptop", 0)
    q = np.linspace(0.0, 0.3, retargeted.num_frames)[:, None]
    out = render_retargeted(
        retargeted, tmp_path / "r.gif", obj=obj, object_q=q, size=64, progress=False
    )
    frames = imageio.mimread(out)
    assert len(frames) == retargeted.num_frames
    assert frames[0].shape[:2] == (64, 64)
    assert not list(tmp_path.glob("*.tmp*")), "temporary file left behind"


def test_video_errors(tmp_path):
    from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError

    with pytest.raises(InvalidChoiceError, match=r"'\.mp4', '\.gif'"):
        write_video(tmp_path / "a.avi", [np.zeros((8, 8, 3), np.uint8)])
    with pytest.raises(InvalidArgumentError, match="no frames"):
        write_video(tmp_path / "a.gif", [])


def test_physics_replay_reports_the_articulation(retargeted):
    T = retargeted.num_frames
    src = np.linspace(0.0, 0.2, T)[:, None]
    rep = physics_replay(retargeted, "laptop", src, instance=0)
    assert rep.object_q.shape == (T, 1) and rep.contacts.shape == (T,)
    assert rep.final_error == pytest.approx(abs(rep.object_q[-1, 0] - 0.2))
    assert rep.max_error >= rep.final_error
    assert rep.followed == (rep.final_error <= np.radians(5))
    assert "object joint 0" in rep.summary()
    with pytest.raises(Exception, match="source_q must have shape"):
        physics_replay(retargeted, "laptop", src[:-1])


def test_cli_refuses_to_write_over_an_input_or_an_existing_video(tmp_path, capsys):
    import argparse

    from haoi_envs.errors import OutputPathError
    from robots.replay.cli import register

    parser = argparse.ArgumentParser(prog="haoi")
    register(parser.add_subparsers(dest="command"))

    def replay(*argv: str) -> int:
        args = parser.parse_args(["replay", *argv])
        return args.func(args)

    result = tmp_path / "res.npz"
    result.write_bytes(b"a retargeting result")
    video = tmp_path / "old.gif"
    video.write_bytes(b"an earlier video")
    q = tmp_path / "q.npy"
    np.save(q, np.zeros((3, 1)))
    for argv in ([str(result), str(result)], [str(result), str(q), "--object-q", str(q)]):
        with pytest.raises(OutputPathError, match="is also an input"):
            replay(*argv, "--overwrite")
    with pytest.raises(OutputPathError, match="already exists; pass --overwrite"):
        replay(str(result), str(video))
    assert result.read_bytes() == b"a retargeting result"
    assert video.read_bytes() == b"an earlier video"
    with pytest.raises(SystemExit):
        parser.parse_args(["replay", "--help"])
    assert "--overwrite" in capsys.readouterr().out


def test_a_video_under_a_regular_file_is_a_clear_error(tmp_path):
    from haoi_envs.errors import OutputPathError

    plain = tmp_path / "plain"
    plain.write_text("x")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        write_video(plain / "a.gif", [np.zeros((8, 8, 3), np.uint8)])
