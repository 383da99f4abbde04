"""Reading HAOI-Lang: a ``torch.utils.data.Dataset`` over one split, and a padding collate.

>>> ds = HaoiLangDataset("data/haoi-lang", split="train", categories=["laptop"])
>>> item = ds[0]                      # dict: tensors (T, ...) + strings
>>> item["keypoints"].shape, item["caption"]
>>> loader = DataLoader(ds, batch_size=32, collate_fn=collate, num_workers=2)
>>> batch = next(iter(loader))        # (B, T_max, ...) tensors, "mask" (B, T_max)
>>> pc = ds.point_cloud(0, frame=50)  # the object's surface at that frame's joint state
"""

from __future__ import annotations

import bisect
import os
from collections.abc import Iterable, Sequence
from dataclasses import fields
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from haoi_envs.constants import CATEGORIES
from haoi_envs.data.errors import CorruptShardError
from haoi_envs.data.manifest import Manifest, ShardEntry, load_manifest
from haoi_envs.data.schema import (
    FLOAT_FIELDS,
    FRAME_FIELDS,
    GOAL,
    INT_FIELDS,
    MASK,
    NUM_FRAMES,
    OBJECT_Q,
    SEQUENCE_FIELDS,
    SPLITS,
    START,
    TEXT_FIELDS,
    SequenceRecord,
)
from haoi_envs.data.shard import ShardReader, sha256_file
from haoi_envs.errors import InvalidArgumentError, check_choice

JOINT_MASK = "joint_mask"
"""Collated key: (B, J_max) bool, which object-joint columns are real (the rest is padding)."""
_FRAME_KEYS = tuple(s.key for s in FRAME_FIELDS)
_J_KEYS = (START, GOAL)


class HaoiLangDataset(Dataset):
    """The sequences of one split of a HAOI-Lang dataset.

    Items are dicts: every per-frame array as a tensor ``(T, ...)`` (float32; ``contacts`` int32),
    per-sequence arrays as tensors, integers and floats as Python numbers, strings (``caption``,
    ``instruction``, ``category`` ...) as ``str``, and ``num_frames``.

    Args:
        root: the dataset directory (with ``manifest.json``).
        split: ``"train"``, ``"val"``, ``"test"`` or ``None`` for all.
        categories: categories to include (``None``: all in the dataset).
        verify: check each shard's SHA-256 against the manifest on opening.

    Raises:
        DatasetError: no manifest. SchemaVersionError: another schema version.
        CorruptShardError: a shard with a bad checksum or unreadable contents (named).
        InvalidChoiceError: unknown split or category.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        split: str | None = "train",
        categories: Iterable[str] | None = None,
        verify: bool = True,
    ):
        self.root = os.fspath(root)
        if split is not None:
            check_choice("split", split, SPLITS)
        cats = None
        if categories is not None:
            cats = [categories] if isinstance(categories, str) else list(categories)
            for c in cats:
                check_choice("category", c, CATEGORIES)
        self.split = split
        self.manifest: Manifest = load_manifest(self.root)
        self.shards: list[ShardEntry] = [
            s for s in self.manifest.shards_of(split, cats) if s.num_sequences > 0
        ]
        self._readers: list[ShardReader] = []
        for s in self.shards:
            path = os.path.join(self.root, s.file)
            if not os.path.isfile(path):
                raise CorruptShardError(path, "file is missing")
            if verify and sha256_file(path) != s.sha256:
                raise CorruptShardError(path, "SHA-256 does not match the manifest")
            r = ShardReader(path)
            if len(r) != s.num_sequences:
                raise CorruptShardError(
                    path, f"holds {len(r)} sequences, the manifest says {s.num_sequences}"
                )
            self._readers.append(r)
        self._starts = np.concatenate([[0], np.cumsum([len(r) for r in self._readers])])
        self._objects: dict = {}

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _locate(self, i: int) -> tuple[ShardReader, int]:
        n = len(self)
        if not isinstance(i, int | np.integer) or not -n <= i < n:
            raise IndexError(f"sequence index {i!r} out of range for {n} sequences")
        i = int(i) % n
        k = bisect.bisect_right(self._starts, i) - 1
        return self._readers[k], i - int(self._starts[k])

    def raw(self, i: int) -> dict:
        """Sequence i as numpy arrays and Python values."""
        r, j = self._locate(i)
        return r.read(j)

    def record(self, i: int) -> SequenceRecord:
        """Sequence i as a validated :class:`~haoi_envs.data.schema.SequenceRecord`."""
        d = self.raw(i)
        return SequenceRecord(**{f.name: d[f.name] for f in fields(SequenceRecord)})

    def __getitem__(self, i: int) -> dict:
        d = self.raw(i)
        out: dict[str, Any] = {}
        for s in FRAME_FIELDS + SEQUENCE_FIELDS:
            out[s.key] = torch.from_numpy(np.ascontiguousarray(d[s.key]))
        for k in (*INT_FIELDS, *FLOAT_FIELDS, *TEXT_FIELDS):
            out[k] = d[k]
        out[NUM_FRAMES] = int(d[_FRAME_KEYS[0]].shape[0])
        return out

    def caption(self, i: int) -> str:
        """The caption of sequence i (no array reads)."""
        r, j = self._locate(i)
        return r.text("caption", j)

    def object(self, i: int):
        """The articulated object of sequence i, rebuilt with ``make_object`` (cached)."""
        from haoi_envs.objects import make_object

        r, j = self._locate(i)
        key = (r.text("category", j), int(r.read_scalar("instance", j)), r.text("variant", j))
        if key not in self._objects:
            self._objects[key] = make_object(key[0], key[1], variant=key[2] or None)
        return self._objects[key]

    def point_cloud(self, i: int, frame: int, n: int = 2048, seed: int = 0):
        """The object's surface points at the joint state of one frame.

        Args:
            i: sequence index.
            frame: frame index (negative counts from the end).
            n: number of points.
            seed: sampling seed.

        Returns:
            ``haoi_envs.objects.PointCloud``: points and normals (n, 3) in the object frame (m),
            part ids and graspable flags (n,).
        """
        r, j = self._locate(i)
        T = r.num_frames(j)
        if not -T <= frame < T:
            raise InvalidArgumentError(f"frame {frame} out of range for a sequence of {T} frames")
        q = r.read_frame(OBJECT_Q, j, frame % T).astype(np.float64)
        return self.object(i).sample_point_cloud(n=n, q=q, seed=seed)

    def close(self) -> None:
        """Closes every shard file."""
        for r in self._readers:
            r.close()


def collate(batch: Sequence[dict]) -> dict:
    """Stacks dataset items into a batch, padding sequences to the longest.

    Per-frame tensors become ``(B, T_max, ...)`` with zeros after each sequence's end and
    ``mask`` ``(B, T_max)`` bool marks real frames. Object-joint columns (``object_q``, ``start``,
    ``goal``) are padded to the largest J with ``joint_mask`` ``(B, J_max)``. Numbers become
    tensors ``(B,)``; strings become lists.

    Raises:
        InvalidArgumentError: an empty batch.
    """
    if not batch:
        raise InvalidArgumentError("cannot collate an empty batch")
    B = len(batch)
    lengths = [int(b[NUM_FRAMES]) for b in batch]
    T = max(lengths)
    J = max(int(b[OBJECT_Q].shape[1]) for b in batch)
    out: dict = {}
    for key in _FRAME_KEYS:
        first = batch[0][key]
        tail = list(first.shape[1:])
        if key == OBJECT_Q:
            tail = [J]
        t = torch.zeros((B, T, *tail), dtype=first.dtype)
        for k, b in enumerate(batch):
            v = b[key]
            if key == OBJECT_Q:
                t[k, : v.shape[0], : v.shape[1]] = v
            else:
                t[k, : v.shape[0]] = v
        out[key] = t
    mask = torch.zeros((B, T), dtype=torch.bool)
    jmask = torch.zeros((B, J), dtype=torch.bool)
    for k, b in enumerate(batch):
        mask[k, : lengths[k]] = True
        jmask[k, : b[OBJECT_Q].shape[1]] = True
    out[MASK] = mask
    out[JOINT_MASK] = jmask
    for s in SEQUENCE_FIELDS:
        if s.key in _J_KEYS:
            t = torch.zeros((B, J), dtype=batch[0][s.key].dtype)
            for k, b in enumerate(batch):
                t[k, : b[s.key].shape[0]] = b[s.key]
            out[s.key] = t
        else:
            out[s.key] = torch.stack([b[s.key] for b in batch])
    for key in INT_FIELDS:
        out[key] = torch.tensor([b[key] for b in batch], dtype=torch.int64)
    for key in FLOAT_FIELDS:
        out[key] = torch.tensor([b[key] for b in batch], dtype=torch.float64)
    out[NUM_FRAMES] = torch.tensor(lengths, dtype=torch.int64)
    for key in TEXT_FIELDS:
        out[key] = [b[key] for b in batch]
    return out
