"""The dataset manifest: schema version, build arguments, splits, shards and statistics.

``manifest.json`` at the dataset root lists every shard with its SHA-256, counts and rejection
reasons, the instance splits, and per-category statistics like the paper's dataset table
(instances, sequences, accepted and rejected attempts, mean frames, distinct captions).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

from haoi_envs.data.errors import DatasetError, SchemaVersionError
from haoi_envs.data.schema import REJECTION_REASONS, SCHEMA_VERSION, SPLITS
from haoi_envs.data.shard import atomic_write_json

MANIFEST_NAME = "manifest.json"
FORMAT_NAME = "HAOI-Lang"


@dataclass(frozen=True)
class ShardEntry:
    """One shard as the manifest lists it.

    Attributes:
        file: path relative to the dataset root.
        category, instance, variant: the object it holds (variant ``""`` when the object's own).
        split: ``"train"``, ``"val"`` or ``"test"``.
        sha256: hex digest of the file.
        bytes: file size.
        num_sequences: accepted sequences.
        num_frames: frames over all its sequences.
        num_rejected: rejected attempts.
        rejected_by_reason: count per reason.
        num_captions: distinct captions.
        fingerprint: the build arguments that determine its contents.
    """

    file: str
    category: str
    instance: int
    variant: str
    split: str
    sha256: str
    bytes: int
    num_sequences: int
    num_frames: int
    num_rejected: int
    rejected_by_reason: dict[str, int]
    num_captions: int
    fingerprint: str

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> ShardEntry:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class Manifest:
    """The contents of ``manifest.json``.

    Attributes:
        schema_version: :data:`~haoi_envs.data.schema.SCHEMA_VERSION` of the writer.
        build: the build arguments.
        splits: ``{category: {split: [instances]}}``.
        shards: every shard.
        stats: ``{category: {...}, "total": {...}}`` (see :func:`category_stats`).
    """

    schema_version: int
    build: dict
    splits: dict[str, dict[str, list[int]]]
    shards: tuple[ShardEntry, ...]
    stats: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "format": FORMAT_NAME,
            "schema_version": self.schema_version,
            "build": self.build,
            "splits": self.splits,
            "stats": self.stats,
            "shards": [s.to_json() for s in self.shards],
        }

    def shards_of(self, split: str | None = None, categories: Iterable[str] | None = None
                  ) -> list[ShardEntry]:  # fmt: skip
        """Shards of one split (``None``: all) and some categories (``None``: all)."""
        cats = None if categories is None else set(categories)
        return [
            s
            for s in self.shards
            if (split is None or s.split == split) and (cats is None or s.category in cats)
        ]


def save_manifest(root: str | os.PathLike, manifest: Manifest) -> str:
    """Writes ``manifest.json`` atomically; returns its path."""
    path = os.path.join(os.fspath(root), MANIFEST_NAME)
    atomic_write_json(path, manifest.to_json())
    return path


def load_manifest(root: str | os.PathLike) -> Manifest:
    """Reads and checks ``manifest.json``.

    Raises:
        DatasetError: no manifest, or one that cannot be parsed.
        SchemaVersionError: written with another schema version.
    """
    path = os.path.join(os.fspath(root), MANIFEST_NAME)
    if not os.path.isfile(path):
        raise DatasetError(
            f"{os.fspath(root)!r} is not a HAOI-Lang dataset (no {MANIFEST_NAME}); build one "
            "with 'haoi data build --out DIR'"
        )
    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except (OSError, ValueError) as e:
        raise DatasetError(f"cannot read {path!r}: {e}") from e
    if d.get("schema_version") != SCHEMA_VERSION:
        raise SchemaVersionError(path, d.get("schema_version"), SCHEMA_VERSION)
    try:
        return Manifest(
            schema_version=int(d["schema_version"]),
            build=dict(d.get("build", {})),
            splits={c: {s: list(v) for s, v in sp.items()} for c, sp in d["splits"].items()},
            shards=tuple(ShardEntry.from_json(s) for s in d["shards"]),
            stats=dict(d.get("stats", {})),
        )
    except (KeyError, TypeError) as e:
        raise DatasetError(f"{path!r} lacks the manifest field {e}") from e


def category_stats(shards: Iterable[ShardEntry]) -> dict:
    """Per-category statistics and a total.

    Returns:
        ``{category: {"instances", "sequences", "attempts", "rejected", "rejected_by_reason",
        "acceptance_rate", "mean_frames", "captions", "bytes", "splits": {split: instances}}}``
        plus ``"total"``.
    """
    groups: dict[str, list[ShardEntry]] = {}
    for s in shards:
        groups.setdefault(s.category, []).append(s)
    out = {c: _stats(v) for c, v in groups.items()}
    out["total"] = _stats([s for v in groups.values() for s in v])
    return out


def _stats(entries: list[ShardEntry]) -> dict:
    seqs = sum(s.num_sequences for s in entries)
    rej = sum(s.num_rejected for s in entries)
    frames = sum(s.num_frames for s in entries)
    reasons: Counter[str] = Counter()
    for s in entries:
        reasons.update(s.rejected_by_reason)
    return {
        "instances": len({(s.category, s.instance, s.variant) for s in entries}),
        "sequences": seqs,
        "attempts": seqs + rej,
        "rejected": rej,
        "rejected_by_reason": {r: int(reasons.get(r, 0)) for r in REJECTION_REASONS},
        "acceptance_rate": round(seqs / (seqs + rej), 4) if seqs + rej else 0.0,
        "mean_frames": round(frames / seqs, 2) if seqs else 0.0,
        "captions": sum(s.num_captions for s in entries),
        "bytes": sum(s.bytes for s in entries),
        "splits": {sp: sum(1 for s in entries if s.split == sp) for sp in SPLITS},
    }


STATS_COLUMNS = (
    ("category", "category", 12),
    ("instances", "inst", 6),
    ("sequences", "accepted", 9),
    ("rejected", "rejected", 9),
    ("acceptance_rate", "rate", 7),
    ("mean_frames", "frames", 7),
    ("captions", "captions", 9),
)


def format_stats_table(stats: dict) -> str:
    """The per-category statistics as a text table (like the paper's dataset table).

    Columns: instances, accepted sequences, rejected attempts, acceptance rate, mean frames per
    sequence, distinct captions; then the rejections by reason.
    """
    head = "".join(f"{title:>{w}}" if i else f"{title:<{w}}"
                   for i, (_, title, w) in enumerate(STATS_COLUMNS))  # fmt: skip
    lines = [head, "-" * len(head)]
    rows = [c for c in stats if c != "total"] + (["total"] if "total" in stats else [])
    for c in rows:
        s = stats[c]
        cells = [f"{c:<{STATS_COLUMNS[0][2]}}"]
        for key, _, w in STATS_COLUMNS[1:]:
            v = s[key]
            cells.append(f"{v:>{w}.2f}" if isinstance(v, float) else f"{v:>{w}}")
        if c == "total":
            lines.append("-" * len(head))
        lines.append("".join(cells))
    reasons = (stats.get("total") or {}).get("rejected_by_reason", {})
    if any(reasons.values()):
        lines.append(
            "rejected by reason: " + ", ".join(f"{r} {n}" for r, n in reasons.items() if n)
        )
    return "\n".join(lines)
