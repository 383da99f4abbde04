"""``haoi data build`` and ``haoi data stats`` through the command-line parser."""

from __future__ import annotations

import argparse
import json

import pytest

from haoi_envs.data.cli import register
from haoi_envs.data.errors import CorruptShardError, OptionalDependencyError


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="haoi")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def _build(out, *extra):
    return _run(["data", "build", "--categories", "box", "stapler", "--instances-per-category",
                 "3", "--grasps-per-instance", "4", "--frames", "5", "--seed", "1", "--out",
                 str(out), "--generator", "test_data_fakes:fake_generator", "--no-progress",
                 "--workers", "1", *extra])  # fmt: skip


def test_workers_default_to_the_cores_available(monkeypatch):
    import os

    from haoi_envs.data import cli

    def parse(argv):
        parser = argparse.ArgumentParser(prog="haoi")
        register(parser.add_subparsers(dest="command"))
        return parser.parse_args(argv)

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 2, 5}, raising=False)
    assert cli.available_cpus() == 3
    assert parse(["data", "build", "--out", "x"]).workers == 3
    assert parse(["data", "build", "--out", "x", "--workers", "1"]).workers == 1
    monkeypatch.delattr(os, "sched_getaffinity")  # no affinity mask (macOS, Windows)
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    assert parse(["data", "build", "--out", "x"]).workers == 6
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert cli.available_cpus() == 1


def test_build_prints_a_summary_table(tmp_path, capsys):
    assert _build(tmp_path) == 0
    out = capsys.readouterr().out
    assert "box" in out and "stapler" in out and "total" in out
    assert "6 shards" in out
    assert _run(["data", "stats", str(tmp_path), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "all 6 shards verified" in out and "instances per split: train 2, val 2, test 2" in out
    assert _run(["data", "stats", str(tmp_path), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)["stats"]
    assert stats["total"]["sequences"] == 6 * 3 and stats["box"]["rejected"] == 3


def test_stats_verify_names_a_damaged_shard(tmp_path):
    _build(tmp_path)
    p = tmp_path / "box" / "box-001.h5"
    raw = bytearray(p.read_bytes())
    raw[len(raw) // 2] ^= 0x10
    p.write_bytes(bytes(raw))
    with pytest.raises(CorruptShardError, match=r"box-001\.h5"):
        _run(["data", "stats", str(tmp_path), "--verify"])


def test_ray_backend_error_without_ray(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails, as when it is absent
    with pytest.raises(OptionalDependencyError, match="ray"):
        _build(tmp_path, "--backend", "ray")


def test_bad_arguments_exit_with_usage():
    with pytest.raises(SystemExit):
        _run(["data", "build", "--out", "x", "--backend", "slurm"])
    with pytest.raises(SystemExit):
        _run(["data"])


def test_stats_names_a_truncated_shard_without_verify(tmp_path, capsys):
    _build(tmp_path)
    capsys.readouterr()
    assert _run(["data", "stats", str(tmp_path)]) == 0
    assert "SHA-256 not checked: --verify checks it" in capsys.readouterr().out
    p = tmp_path / "stapler" / "stapler-002.h5"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    for extra in ([], ["--json"], ["--verify"]):
        with pytest.raises(CorruptShardError, match=r"stapler-002\.h5.*truncated"):
            _run(["data", "stats", str(tmp_path), *extra])
    assert json.loads((tmp_path / "manifest.json").read_text())["stats"]  # left as it was


def test_show_never_writes_over_the_dataset_or_an_existing_video(tmp_path):
    from haoi_envs.errors import OutputPathError

    _build(tmp_path)
    manifest = tmp_path / "manifest.json"
    before = manifest.read_bytes()
    shard = next((tmp_path / "box").glob("*.h5"))
    for out in (manifest, shard):
        with pytest.raises(OutputPathError, match="is also an input"):
            _run(["data", "show", str(tmp_path), "--out", str(out), "--overwrite"])
    video = tmp_path / "old.gif"
    video.write_bytes(b"an earlier video")
    with pytest.raises(OutputPathError, match="already exists; pass --overwrite"):
        _run(["data", "show", str(tmp_path), "--out", str(video)])
    assert manifest.read_bytes() == before and video.read_bytes() == b"an earlier video"


def test_task_sampling_reaches_the_generator_options(tmp_path, monkeypatch):
    from haoi_envs.data import build

    seen = []

    def capture(config, **_):
        seen.append(config)
        raise SystemExit(0)

    monkeypatch.setattr(build, "build_dataset", capture)
    for extra, options in (((), {}), (("--task-sampling", "table"), {"task_sampling": "table"})):
        with pytest.raises(SystemExit):
            _run(["data", "build", "--out", str(tmp_path / "d"), *extra])
        assert seen[-1].options == options
    with pytest.raises(SystemExit):
        _run(["data", "build", "--out", "x", "--task-sampling", "random"])
