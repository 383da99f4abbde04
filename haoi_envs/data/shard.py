"""One HDF5 shard of HAOI-Lang: the accepted sequences of one object instance and its rejects.

Layout (sequences of different lengths are stored back to back; ``frame_offset`` indexes them):

* ``/frames/<key>``: each per-frame array of :data:`~haoi_envs.data.schema.FRAME_FIELDS`,
  concatenated over sequences: ``(sum T, ...)``;
* ``/sequences/frame_offset``: ``(N + 1,)`` int64, sequence i has frames
  ``frame_offset[i]:frame_offset[i + 1]``;
* ``/sequences/<key>``: per-sequence arrays ``(N, ...)``, integers, floats and UTF-8 strings;
* ``/rejected/<field>``: the rejected attempts (:class:`~haoi_envs.data.schema.RejectedAttempt`);
* root attributes: ``schema_version``, ``num_sequences``, ``num_rejected``, ``fingerprint`` (the
  build arguments that made it) and any extra attributes of the writer.

Files are written to a temporary name in the same folder, flushed to disk, then renamed with
``os.replace``, so a shard under its final name is always complete.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import h5py
import numpy as np

from haoi_envs.atomic import (  # noqa: F401  (re-exported: the shard writers' helpers)
    TMP_MARKER,
    atomic_write,
    atomic_write_bytes,
    atomic_write_json,
    temporary_path,
)
from haoi_envs.data.errors import CorruptShardError, SchemaVersionError
from haoi_envs.data.schema import (
    FLOAT_FIELDS,
    FRAME_FIELDS,
    INT_FIELDS,
    SCHEMA_VERSION,
    SEQUENCE_FIELDS,
    TEXT_FIELDS,
    RejectedAttempt,
    SequenceRecord,
)

FRAMES_GROUP = "frames"
SEQUENCES_GROUP = "sequences"
REJECTED_GROUP = "rejected"
FRAME_OFFSET = "frame_offset"
COMPRESSION = "gzip"
COMPRESSION_LEVEL = 1
CHUNK_FRAMES = 2048
"""Frames per HDF5 chunk of the per-frame arrays."""
"""Temporary files carry this in their name; a build removes stale ones."""

_STR = h5py.string_dtype("utf-8")


def sha256_file(path: str | os.PathLike, block: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def write_shard(
    path: str | os.PathLike,
    records: Sequence[SequenceRecord],
    rejected: Sequence[RejectedAttempt] = (),
    attrs: dict | None = None,
) -> str:
    """Writes one shard atomically.

    Args:
        path: the final file name (``.h5``).
        records: accepted sequences; all must have the same joint count J.
        rejected: rejected attempts.
        attrs: extra root attributes (str, numbers; dicts are stored as JSON).

    Returns:
        The SHA-256 of the written file.

    Raises:
        InvalidArgumentError: records with different joint counts.
    """
    from haoi_envs.errors import InvalidArgumentError

    path = os.fspath(path)
    joints = {r.num_joints for r in records}
    if len(joints) > 1:
        raise InvalidArgumentError(
            f"a shard holds sequences of one object; got joint counts {sorted(joints)}"
        )

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w", libver="latest") as f:
            _write_contents(f, records, rejected, attrs or {})

    atomic_write(path, write)
    return sha256_file(path)


def _tail(shape: tuple[int | str, ...], J: int) -> tuple[int, ...]:
    """A field's shape (without its ``"T"``) with ``"J"`` replaced by ``J`` joints."""
    return tuple(J if d == "J" else int(d) for d in shape)


def _dataset(group: h5py.Group, name: str, data: np.ndarray, chunk_rows: int | None = None):
    kw = {}
    if data.size > 0 and data.dtype != object:
        rows = max(1, min(len(data), chunk_rows or len(data)))
        kw = dict(
            chunks=(rows, *data.shape[1:]),
            compression=COMPRESSION,
            compression_opts=COMPRESSION_LEVEL,
            shuffle=True,
        )
    group.create_dataset(name, data=data, **kw)


def _write_contents(f: h5py.File, records, rejected, attrs: dict) -> None:
    f.attrs["schema_version"] = SCHEMA_VERSION
    f.attrs["num_sequences"] = len(records)
    f.attrs["num_rejected"] = len(rejected)
    for k, v in attrs.items():
        f.attrs[k] = json.dumps(v) if isinstance(v, dict | list | tuple) else v
    frames = f.create_group(FRAMES_GROUP)
    seqs = f.create_group(SEQUENCES_GROUP)
    lengths = np.array([r.num_frames for r in records], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    seqs.create_dataset(FRAME_OFFSET, data=offsets)
    J = records[0].num_joints if records else 1
    for spec in FRAME_FIELDS:
        tail = _tail(spec.shape[1:], J)
        if records:
            data = np.concatenate([getattr(r, spec.key) for r in records], axis=0)
        else:
            data = np.zeros((0, *tail), dtype=spec.dtype)
        _dataset(frames, spec.key, data, CHUNK_FRAMES)
    for spec in SEQUENCE_FIELDS:
        tail = _tail(spec.shape, J)
        data = (
            np.stack([getattr(r, spec.key) for r in records])
            if records
            else np.zeros((0, *tail), dtype=spec.dtype)
        )
        _dataset(seqs, spec.key, data)
    for key in INT_FIELDS:
        seqs.create_dataset(key, data=np.array([getattr(r, key) for r in records], np.int64))
    for key in FLOAT_FIELDS:
        seqs.create_dataset(key, data=np.array([getattr(r, key) for r in records], np.float64))
    for key in TEXT_FIELDS:
        seqs.create_dataset(key, data=[getattr(r, key) for r in records], dtype=_STR)
    rej = f.create_group(REJECTED_GROUP)
    for fld in fields(RejectedAttempt):
        vals = [getattr(a, fld.name) for a in rejected]
        if fld.type in ("int", int):
            rej.create_dataset(fld.name, data=np.array(vals, dtype=np.int64))
        else:
            rej.create_dataset(fld.name, data=vals, dtype=_STR)


class ShardReader:
    """Reads sequences from one shard (opens the file lazily, once per process).

    Args:
        path: the shard file.

    Raises:
        CorruptShardError: the file cannot be opened or lacks the HAOI-Lang layout.
        SchemaVersionError: the shard was written with another schema version.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self._file: h5py.File | None = None
        self._pid: int | None = None
        f = self._open()
        try:
            self.offsets = f[SEQUENCES_GROUP][FRAME_OFFSET][()]  # (N + 1,)
            self.attrs = {k: _attr(v) for k, v in f.attrs.items()}
            self._text = {k: [s.decode() if isinstance(s, bytes) else s
                              for s in f[SEQUENCES_GROUP][k][()]] for k in TEXT_FIELDS}  # fmt: skip
            self._scalars = {k: f[SEQUENCES_GROUP][k][()] for k in (*INT_FIELDS, *FLOAT_FIELDS)}
            self._seq_arrays = {s.key: f[SEQUENCES_GROUP][s.key][()] for s in SEQUENCE_FIELDS}
            self._frame_ds = {s.key: f[FRAMES_GROUP][s.key] for s in FRAME_FIELDS}
        except (KeyError, OSError, ValueError) as e:
            self.close()
            raise CorruptShardError(self.path, f"missing or unreadable data ({e})") from e
        if len(self.offsets) - 1 != int(self.attrs.get("num_sequences", -1)):
            self.close()
            raise CorruptShardError(self.path, "sequence index does not match its count")

    def _open(self) -> h5py.File:
        if self._file is not None and self._pid == os.getpid():
            return self._file
        try:
            f = h5py.File(self.path, "r")
        except (OSError, ValueError) as e:
            raise CorruptShardError(self.path, f"cannot be opened as HDF5 ({e})") from e
        version = _attr(f.attrs.get("schema_version"))
        if version != SCHEMA_VERSION:
            f.close()
            raise SchemaVersionError(self.path, version, SCHEMA_VERSION)
        self._file, self._pid = f, os.getpid()
        if hasattr(self, "_frame_ds"):
            self._frame_ds = {s.key: f[FRAMES_GROUP][s.key] for s in FRAME_FIELDS}
        return f

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_file"], state["_pid"], state["_frame_ds"] = None, None, None
        return state

    def num_frames(self, i: int) -> int:
        """Frame count of sequence i."""
        return int(self.offsets[i + 1] - self.offsets[i])

    def text(self, key: str, i: int) -> str:
        """A string field of sequence i (e.g. ``"caption"``)."""
        return self._text[key][i]

    def read_scalar(self, key: str, i: int):
        """An integer or float field of sequence i (e.g. ``"instance"``)."""
        return self._scalars[key][i].item()

    def read_frame(self, key: str, i: int, frame: int) -> np.ndarray:
        """One frame of a per-frame array of sequence i."""
        self._open()
        return self._frame_ds[key][int(self.offsets[i]) + frame]

    def read(self, i: int) -> dict:
        """Every field of sequence i: numpy arrays, ints, floats and strings by key."""
        self._open()
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        try:
            out = {k: ds[a:b] for k, ds in self._frame_ds.items()}
        except (OSError, ValueError, KeyError) as e:
            raise CorruptShardError(self.path, f"sequence {i} cannot be read ({e})") from e
        for k, v in self._seq_arrays.items():
            out[k] = v[i]
        for k, v in self._scalars.items():
            out[k] = v[i].item()
        for k, v in self._text.items():
            out[k] = v[i]
        return out

    def record(self, i: int) -> SequenceRecord:
        """Sequence i as a validated :class:`SequenceRecord`."""
        d = self.read(i)
        return SequenceRecord(**{f.name: d[f.name] for f in fields(SequenceRecord)})

    def rejected(self) -> list[RejectedAttempt]:
        """The shard's rejected attempts."""
        f = self._open()
        g = f[REJECTED_GROUP]
        cols: dict[str, list[Any]] = {}
        for fld in fields(RejectedAttempt):
            vals = g[fld.name][()]
            cols[fld.name] = [v.decode() if isinstance(v, bytes) else v for v in vals]
        n = len(cols["reason"])
        out = []
        for i in range(n):
            row: dict[str, Any] = {
                k: (int(v[i]) if k in ("seed", "joint") else v[i]) for k, v in cols.items()
            }
            out.append(RejectedAttempt(**row))
        return out

    def close(self) -> None:
        """Closes the file (it reopens on the next read)."""
        if self._file is not None:
            try:
                self._file.close()
            except Exception:
                pass
        self._file = None

    def __del__(self):
        self.close()


def _attr(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    return v
