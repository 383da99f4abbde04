"""Output paths of the ``haoi`` commands, in one place.

Every command that writes a file checks its output here before doing the work:

- an output is never one of the command's inputs (the same file, through any path or link);
- an existing output is refused unless ``--overwrite`` is given (:func:`add_overwrite_argument`);
- a path that cannot be created (a folder of it is a regular file) is a one-line
  :class:`~haoi_envs.errors.OutputPathError`, not an ``OSError`` traceback.

Files written through :func:`tempfile.mkstemp` (mode 0600) or folders made by
:func:`tempfile.mkdtemp` (mode 0700) and then renamed into place get the mode a plain ``open`` or
``mkdir`` would have given them (:func:`apply_umask`), so outputs respect the umask like other
tools' do.

``policies`` and ``robots`` import this module; it imports neither.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterable
from pathlib import Path

from haoi_envs.errors import OutputPathError

OVERWRITE_FLAG = "--overwrite"

__all__ = [
    "OVERWRITE_FLAG",
    "add_overwrite_argument",
    "apply_umask",
    "check_output",
    "current_umask",
    "make_dirs",
    "same_file",
]


def add_overwrite_argument(
    parser: argparse.ArgumentParser, what: str = "an existing output file"
) -> None:
    """Adds ``--overwrite`` (``args.overwrite``) to a command that writes files.

    Args:
        parser: the command's parser.
        what: what it replaces, for the help text (e.g. ``"an existing OUT"``).
    """
    parser.add_argument(
        OVERWRITE_FLAG,
        action="store_true",
        help=f"replace {what} (refused by default; an input is never replaced)",
    )


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name the same file (through links, ``..`` or hard links)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare the resolved paths
        return os.path.realpath(a) == os.path.realpath(b)


def check_output(
    path: str | os.PathLike,
    *,
    inputs: Iterable[str | os.PathLike | None] = (),
    overwrite: bool = False,
    what: str = "output",
) -> Path:
    """Refuses an output path that would destroy an input or an existing file.

    Args:
        path: the file the command will write.
        inputs: the files the command reads (``None`` entries are skipped).
        overwrite: whether an existing output may be replaced (``--overwrite``).
        what: how to name the output in errors, e.g. ``"result file"``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputPathError: the output is one of the inputs, is an existing directory, exists and
            ``overwrite`` is false, or lies under a regular file.
    """
    out = Path(path)
    for src in inputs:
        if src is not None and same_file(out, src):
            raise OutputPathError(
                f"{what} {str(out)!r} is also an input ({os.fspath(src)!r}); writing it would "
                f"destroy the input: choose another {what} path"
            )
    if out.is_dir():
        raise OutputPathError(f"{what} {str(out)!r} is a directory; give a file path")
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise OutputPathError(
            f"{what} {str(out)!r} already exists; pass {OVERWRITE_FLAG} to replace it, or choose "
            "another path"
        )
    _check_folders(out.parent, f"cannot write {what} {str(out)!r}")
    return out


def make_dirs(path: str | os.PathLike, what: str = "output directory") -> Path:
    """Creates a directory and its parents (like ``mkdir -p``) with a one-line error.

    Args:
        path: the directory.
        what: how to name it in errors, e.g. ``"run directory"``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputPathError: the path, or a folder above it, is a regular file, or it cannot be
            created (permissions, a read-only file system ...).
    """
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise OutputPathError(
            f"{what} {str(d)!r} is a file, not a directory; give a directory path"
        )
    _check_folders(d.parent, f"cannot create {what} {str(d)!r}")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputPathError(f"cannot create {what} {str(d)!r}: {e.strerror or e}") from None
    return d


def _check_folders(folder: Path, prefix: str) -> None:
    """Raises if the nearest existing ancestor of ``folder`` (itself included) is not a folder."""
    for p in (folder, *folder.parents):
        if p.exists():
            if not p.is_dir():
                raise OutputPathError(f"{prefix}: {str(p)!r} is a file, not a directory")
            return


def current_umask() -> int:
    """The process's umask (read from ``/proc`` where it can be, so no thread sees it changed)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def apply_umask(path: str | os.PathLike, directory: bool = False) -> None:
    """Gives a temporary file or folder the mode a plain ``open``/``mkdir`` would have.

    ``tempfile.mkstemp`` creates files 0600 and ``tempfile.mkdtemp`` folders 0700 whatever the
    umask; call this before renaming them into place.

    Args:
        path: the file or folder.
        directory: whether it is a folder (0777 before the umask; files 0666).
    """
    base = 0o777 if directory else 0o666
    os.chmod(path, base & ~current_umask())


def add_quiet_argument(parser) -> None:
    """Adds ``--quiet`` (no progress bar) to a subcommand, the one name every subcommand uses.

    ``--no-progress``, the older spelling of some subcommands, still works (hidden from the
    help) and sets the same ``args.quiet``.
    """
    import argparse

    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)
