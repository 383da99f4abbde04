"""HAOI-Lang: language-annotated hand-articulated-object manipulation sequences.

* :mod:`~haoi_envs.data.schema`: the format (``SCHEMA_VERSION``, keys, :class:`SequenceRecord`);
* :mod:`~haoi_envs.data.captions`: captions and instructions computed from the numbers;
* :mod:`~haoi_envs.data.shard`, :mod:`~haoi_envs.data.manifest`, :mod:`~haoi_envs.data.splits`:
  storage (sharded HDF5, ``manifest.json`` with checksums and statistics, instance splits);
* :mod:`~haoi_envs.data.build`: the resumable parallel build (``haoi data build``);
* :mod:`~haoi_envs.data.dataset`: :class:`HaoiLangDataset` (torch) and :func:`collate`;
* :mod:`~haoi_envs.data.grasps`, :mod:`~haoi_envs.data.synthesis`: grasp fitting and
  physics-validated sequence synthesis;
* :mod:`~haoi_envs.data.replay`: rendering a sequence with its caption.

Names are imported lazily so that ``import haoi_envs.data`` stays light (no torch, no MuJoCo).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "SCHEMA_VERSION": "haoi_envs.data.schema",
    "SequenceRecord": "haoi_envs.data.schema",
    "RejectedAttempt": "haoi_envs.data.schema",
    "MotionFacts": "haoi_envs.data.captions",
    "describe": "haoi_envs.data.captions",
    "caption": "haoi_envs.data.captions",
    "instruction": "haoi_envs.data.captions",
    "BuildConfig": "haoi_envs.data.build",
    "build_dataset": "haoi_envs.data.build",
    "HaoiLangDataset": "haoi_envs.data.dataset",
    "collate": "haoi_envs.data.dataset",
    "load_manifest": "haoi_envs.data.manifest",
    "assign_splits": "haoi_envs.data.splits",
    "DatasetError": "haoi_envs.data.errors",
    "CorruptShardError": "haoi_envs.data.errors",
    "SchemaVersionError": "haoi_envs.data.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'haoi_envs.data' has no attribute {name!r}")
