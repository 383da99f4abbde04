"""One atomic-write helper and one video writer for every file haoi writes."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from haoi_envs.atomic import (
    atomic_savez,
    atomic_write,
    atomic_write_json,
    temporary_path,
    temporary_target,
)
from haoi_envs.video import write_video


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "a.json"
    atomic_write_json(p, {"x": 1})

    def half(tmp: str) -> None:
        with open(tmp, "w") as f:
            f.write('{"x": ')
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError, match="killed"):
        atomic_write(p, half)
    assert json.loads(p.read_text()) == {"x": 1}
    assert sorted(os.listdir(tmp_path)) == ["a.json"]


def test_temporaries_are_hidden_beside_their_target_and_recognised(tmp_path):
    t = temporary_path(tmp_path / "latest.json", suffix=".npz")
    name = os.path.basename(t)
    assert os.path.dirname(t) == str(tmp_path) and name.startswith(".latest.json.tmp-")
    assert temporary_target(name) == "latest.json" and temporary_target("latest.json") is None
    assert t != temporary_path(tmp_path / "latest.json", suffix=".npz")


def test_npz_round_trip_refuses_pickled_objects(tmp_path):
    p = atomic_savez(tmp_path / "s.npz", {"a": np.arange(3), "t": "open"}, compressed=True)
    with np.load(p, allow_pickle=False) as z:
        assert z["a"].tolist() == [0, 1, 2] and str(z["t"]) == "open"
    with pytest.raises(ValueError):
        atomic_savez(tmp_path / "o.npz", {"o": np.array([{}, 1], dtype=object)})
    assert not (tmp_path / "o.npz").exists()
    assert [n for n in os.listdir(tmp_path) if temporary_target(n)] == []


def test_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        p = atomic_write_json(tmp_path / "m.json", [])
    finally:
        os.umask(old)
    assert os.stat(p).st_mode & 0o777 == 0o644


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_one_video_writer_for_arrays_and_frame_lists(tmp_path, ext):
    import imageio.v3 as iio

    frames = [np.full((32, 48, 3), 40 * k, np.uint8) for k in range(5)]
    p = write_video(tmp_path / f"v{ext}", frames, fps=12.5)
    v = iio.imread(p)
    assert v.shape[0] == 5 and v.shape[1:3] == (32, 48)
    assert write_video(tmp_path / f"w{ext}", np.stack(frames), fps=25) == str(tmp_path / f"w{ext}")
    from haoi_envs.data.replay import write_video as from_replay
    from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
    from robots.replay import write_video as from_robots

    assert from_replay is write_video and from_robots is write_video
    with pytest.raises(InvalidArgumentError, match="fps must be positive"):
        write_video(tmp_path / f"z{ext}", frames, fps=0)
    with pytest.raises(InvalidChoiceError, match="video extension"):
        write_video(tmp_path / "z.avi", frames)
