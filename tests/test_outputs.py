"""Output paths of the commands: never an input, an existing file only with --overwrite, one-line
errors, modes that follow the umask; the ``haoi`` entry point's exit codes."""

from __future__ import annotations

import argparse
import os
import tempfile

import pytest

from haoi_envs.cli import main as cli_main
from haoi_envs.cli.outputs import (
    add_overwrite_argument,
    apply_umask,
    check_output,
    current_umask,
    make_dirs,
)
from haoi_envs.errors import HaoiError, OutputPathError, RunInterruptedError


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def test_an_output_is_never_an_input(tmp_path):
    src = tmp_path / "in.npy"
    src.write_bytes(b"data")
    link = tmp_path / "link.npy"
    link.symlink_to(src)
    for out in (src, tmp_path / "." / "in.npy", link):
        with pytest.raises(OutputPathError, match="is also an input"):
            check_output(out, inputs=[src], overwrite=True)
    assert src.read_bytes() == b"data"
    assert check_output(tmp_path / "new.npz", inputs=[src, None]) == tmp_path / "new.npz"


def test_an_existing_output_needs_overwrite(tmp_path):
    out = tmp_path / "out.npz"
    out.write_bytes(b"old")
    with pytest.raises(OutputPathError, match="already exists; pass --overwrite"):
        check_output(out)
    assert check_output(out, overwrite=True) == out
    with pytest.raises(OutputPathError, match="is a directory"):
        check_output(tmp_path, overwrite=True)
    p = argparse.ArgumentParser()
    add_overwrite_argument(p)
    assert p.parse_args(["--overwrite"]).overwrite and not p.parse_args([]).overwrite
    assert "--overwrite" in p.format_help()


def test_paths_under_a_regular_file_are_one_line_errors(tmp_path):
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        check_output(plain / "sub" / "out.npz")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        make_dirs(plain / "run")
    with pytest.raises(OutputPathError, match=r"run directory .* is a file, not a directory"):
        make_dirs(plain, "run directory")
    assert make_dirs(tmp_path / "a" / "b").is_dir()


def test_temporary_files_get_the_umask_mode(tmp_path, umask_022):
    assert current_umask() == 0o022
    fd, f = tempfile.mkstemp(dir=tmp_path)
    os.close(fd)
    d = tempfile.mkdtemp(dir=tmp_path)
    apply_umask(f)
    apply_umask(d, directory=True)
    assert os.stat(f).st_mode & 0o777 == 0o644
    assert os.stat(d).st_mode & 0o777 == 0o755
    os.umask(0o077)
    apply_umask(f)
    assert os.stat(f).st_mode & 0o777 == 0o600


def _fake_parser(exc: BaseException):
    def build_parser():
        p = argparse.ArgumentParser(prog="haoi")
        sub = p.add_subparsers(dest="command")

        def fail(args):
            raise exc

        sub.add_parser("boom").set_defaults(func=fail)
        return p

    return build_parser


@pytest.mark.parametrize(
    "exc, code, words",
    [
        (HaoiError("bad thing"), 2, "haoi boom: error: bad thing"),
        (RunInterruptedError("stopped; resume with X"), 130, "haoi boom: interrupted: stopped"),
        (KeyboardInterrupt(), 130, "haoi boom: interrupted"),
    ],
)
def test_exit_codes_and_one_line_messages(monkeypatch, capsys, exc, code, words):
    monkeypatch.setattr(cli_main, "build_parser", _fake_parser(exc))
    assert cli_main.main(["boom"]) == code
    err = capsys.readouterr().err
    assert err.startswith(words) and err.count("\n") == 1 and "Traceback" not in err
