"""The ``haoi`` command: subcommands assembled from every package, and their behaviour."""

from __future__ import annotations

import pytest

from haoi_envs.cli.main import build_parser, main


def test_subcommands_from_every_package_are_assembled():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"objects", "demo", "data", "retarget", "replay", "train"} <= set(sub.choices)


def test_objects_list(capsys):
    assert main(["objects", "list"]) == 0
    out = capsys.readouterr().out
    for word in ("laptop", "eyeglasses", "drawer", "rack", "prismatic", "revolute"):
        assert word in out


def test_objects_show_writes_png_and_prints_joints(tmp_path, capsys):
    out = tmp_path / "cab.png"
    assert main(["objects", "show", "cabinet", "--instance", "1", "--out", str(out),
                 "--size", "96"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert out.stat().st_size > 1000
    assert "prismatic" in text and "range" in text and "size" in text


def test_unknown_category_is_a_clear_error(capsys):
    assert main(["objects", "show", "laptpo", "--out", "/dev/null"]) == 2
    err = capsys.readouterr().err
    assert "unknown category 'laptpo'" in err and "Did you mean 'laptop'" in err


def test_demo_writes_a_picture_per_category(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--steps", "2", "--size", "64",
                 "--categories", "laptop", "scissors"]) == 0  # fmt: skip
    assert (tmp_path / "laptop.png").exists() and (tmp_path / "scissors.png").exists()
    assert (tmp_path / "gallery.png").stat().st_size > 1000
    assert "Open the laptop's" in capsys.readouterr().out


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["nonsense"])
