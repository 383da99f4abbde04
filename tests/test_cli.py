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


def test_objects_list_size_ranges_cover_every_instance(capsys):
    import json

    import numpy as np

    from haoi_envs.objects import INSTANCES_PER_CATEGORY, make_object

    assert main(["objects", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    for r in rows:
        sizes = 100 * np.array(
            [make_object(r["category"], i, variant=r["variant"]).size_m
             for i in range(INSTANCES_PER_CATEGORY)]
        )  # fmt: skip
        assert r["size_min_cm"] == sizes.min(0).round(1).tolist(), r["category"]
        assert r["size_max_cm"] == sizes.max(0).round(1).tolist(), r["category"]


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
    assert main(["objects", "gallery", "--out", str(tmp_path), "--steps", "2", "--size", "64",
                 "--categories", "laptop", "scissors"]) == 0  # fmt: skip
    assert (tmp_path / "laptop.png").exists() and (tmp_path / "scissors.png").exists()
    assert (tmp_path / "gallery.png").stat().st_size > 1000
    assert "Open the laptop's" in capsys.readouterr().out


def test_demo_pictures_have_a_light_sky_and_the_gallery_no_blank_cell(tmp_path, capsys):
    import imageio.v3 as iio
    import numpy as np

    from haoi_envs.cli.gallery import _gallery, gallery_columns

    assert main(["objects", "gallery", "--out", str(tmp_path), "--steps", "1", "--size", "64",
                 "--categories", "cabinet"]) == 0  # fmt: skip
    img = iio.imread(tmp_path / "cabinet.png")
    assert img[:4].mean() > 180  # the sky above the floor is light, not black
    assert [gallery_columns(n) for n in range(1, 11)] == [1, 2, 3, 4, 3, 3, 4, 4, 3, 4]
    tiles = [np.full((40, 50, 3), 10 * k, np.uint8) for k in range(7)]
    g = _gallery(tiles, [f"c{k}" for k in range(7)], note="seven pictures")
    assert g.shape == (2 * (40 + 22), 4 * 50, 3)
    cell = g[62:102, 150:200]  # the eighth cell, beside the seventh picture
    assert (cell != 255).any(axis=-1).mean() > 0.9  # the note tile, not a blank cell
    capsys.readouterr()


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["nonsense"])


def test_objects_show_keeps_an_existing_picture_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "cab.png"
    out.write_bytes(b"an earlier picture")
    assert main(["objects", "show", "cabinet", "--out", str(out), "--size", "32"]) == 2
    err = capsys.readouterr().err
    assert "already exists; pass --overwrite" in err and err.count("\n") == 1
    assert out.read_bytes() == b"an earlier picture"
    assert main(["objects", "show", "cabinet", "--out", str(out), "--size", "32",
                 "--overwrite"]) == 0  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_demo_keeps_existing_pictures_and_names_a_file_in_the_way(tmp_path, capsys):
    (tmp_path / "gallery.png").write_bytes(b"an earlier gallery")
    assert main(["objects", "gallery", "--out", str(tmp_path), "--categories", "laptop"]) == 2
    assert "gallery.png' already exists; pass --overwrite" in capsys.readouterr().err
    plain = tmp_path / "plain"
    plain.write_text("x")
    assert main(["objects", "gallery", "--out", str(plain), "--categories", "laptop"]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err


def _subparsers(parser, prefix=()):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name), sub
                yield from _subparsers(sub, (*prefix, name))


def test_quiet_is_one_flag_everywhere():
    from haoi_envs.cli.main import build_parser

    with_bar = {
        ("demo",), ("data", "build"), ("train", "tokenizer"), ("train", "lm"),
        ("train", "evaluator"), ("eval", "generation"), ("demos", "build"), ("imitate",),
        ("eval-policy",), ("eval", "policy"),
    }  # fmt: skip
    seen = set()
    for path, sub in _subparsers(build_parser()):
        opts = {o: a.dest for a in sub._actions for o in a.option_strings}
        if "--no-progress" in opts:  # the older spelling: an alias of --quiet
            assert opts["--no-progress"] == opts.get("--quiet") == "quiet", path
        if "--quiet" in opts:
            seen.add(path)
    assert with_bar <= seen, with_bar - seen


def test_the_dataset_is_given_with_data_everywhere(capsys):
    from haoi_envs.cli.main import build_parser

    for path, sub in _subparsers(build_parser()):
        opts = {o for a in sub._actions for o in a.option_strings}
        takes_dataset = any(a.dest in ("data", "dir") for a in sub._actions if not a.option_strings)
        assert not takes_dataset or "--data" in opts, path
    assert main(["data", "stats"]) == 2
    assert "no dataset given: pass --data DIR" in capsys.readouterr().err
    assert main(["data", "stats", "--data", "a", "b"]) == 2
    assert "two datasets given" in capsys.readouterr().err


def test_library_warnings_reach_the_terminal_through_logging(capsys):
    import logging

    from haoi_envs.cli.main import configure_logging

    configure_logging()
    configure_logging()  # idempotent: one handler
    logging.getLogger("policies.evaluator.trainer").warning("%d val sequences", 3)
    logging.getLogger("robots.demos").info("kept %d", 2)
    err = capsys.readouterr().err
    assert err == "warning: 3 val sequences\nkept 2\n"
