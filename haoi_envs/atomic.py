"""Atomic file writes: a temporary file beside the target, then ``os.replace``.

Every file haoi writes goes through :func:`atomic_write` (or one of its forms), so a file under its
final name is always complete: a crash or a kill leaves at most a hidden temporary, never a
truncated output. Temporaries are opened with ``open`` (the umask decides their mode, as for any
other file) and removed when the write fails.
"""

from __future__ import annotations

import json
import os
import re
import uuid
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

TMP_MARKER = ".tmp-"
"""Part of every temporary file's name (``.<name>.tmp-<pid>-<random><suffix>``)."""


def temporary_path(path: str | os.PathLike, suffix: str = "") -> str:
    """A unique hidden temporary name next to ``path`` (same folder, so the rename is atomic).

    Args:
        path: the final file name.
        suffix: appended to the temporary name, for writers that pick the format by extension
            (``".npz"``, ``".mp4"``).
    """
    path = os.fspath(path)
    d, name = os.path.split(path)
    return os.path.join(d, f".{name}{TMP_MARKER}{os.getpid()}-{uuid.uuid4().hex[:8]}{suffix}")


_TEMPORARY = re.compile(r"^\.(?P<target>.+)" + re.escape(TMP_MARKER) + r"\d+-[0-9a-f]{8}(\.\w+)?$")


def temporary_target(name: str) -> str | None:
    """The final file name a temporary of :func:`temporary_path` was for (``None``: not one)."""
    m = _TEMPORARY.match(name)
    return None if m is None else m.group("target")


def _fsync_dir(d: str) -> None:
    try:
        fd = os.open(d or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(
    path: str | os.PathLike,
    write: Callable[[str], Any],
    suffix: str = "",
    fsync: bool = True,
) -> str:
    """Writes a file atomically through a writer that takes a file name.

    Args:
        path: the final file name (its folder is created if missing).
        write: called with the temporary file's name; writes the whole file there.
        suffix: the temporary name's ending (see :func:`temporary_path`).
        fsync: flush the file and its folder to disk before and after the rename.

    Returns:
        ``path``.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = temporary_path(path, suffix)
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    if fsync:
        _fsync_dir(folder)
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Writes bytes atomically; returns ``path``."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> str:
    """Writes UTF-8 text atomically; returns ``path``."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 1, **dumps: Any) -> str:
    """Writes JSON atomically (keys in insertion order unless ``sort_keys=True``)."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, **dumps) + "\n")


def atomic_savez(
    path: str | os.PathLike, arrays: Mapping[str, Any], compressed: bool = False
) -> str:
    """Writes arrays as ``.npz`` atomically (numbers and strings only: no pickled objects).

    Args:
        path: the final file name (``.npz``).
        arrays: name -> array (anything ``np.asarray`` turns into a non-object array).
        compressed: deflate the members.
    """
    data = {k: np.asarray(v) for k, v in arrays.items()}
    save = np.savez_compressed if compressed else np.savez

    def write(tmp: str) -> None:
        save(tmp, allow_pickle=False, **data)

    return atomic_write(path, write, suffix=".npz")
