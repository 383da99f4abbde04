"""Shards, manifest and splits: round trips, atomic writes, checksums, instance-disjoint splits."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from test_data_fakes import fake_record

from haoi_envs.data.errors import CorruptShardError, DatasetError, SchemaVersionError
from haoi_envs.data.manifest import (
    MANIFEST_NAME,
    Manifest,
    ShardEntry,
    category_stats,
    format_stats_table,
    load_manifest,
    save_manifest,
)
from haoi_envs.data.schema import FRAME_FIELDS, SCHEMA_VERSION, SEQUENCE_FIELDS, RejectedAttempt
from haoi_envs.data.shard import ShardReader, atomic_write_json, sha256_file, write_shard
from haoi_envs.data.splits import assign_splits, split_counts
from haoi_envs.errors import InvalidArgumentError


def _records(n=5, frames=9, category="laptop"):
    return [fake_record(category, 2, k, 11, frames) for k in range(n)]


def test_shard_round_trip(tmp_path):
    recs = _records()
    rej = [RejectedAttempt("penetration", 5, "close", 0, "lid_front_edge", "2.4 mm")]
    path = tmp_path / "a" / "s.h5"
    digest = write_shard(path, recs, rej, {"note": "x", "joint_names": ["hinge"]})
    assert digest == sha256_file(path)
    r = ShardReader(path)
    assert len(r) == 5
    assert [r.num_frames(i) for i in range(5)] == [9, 8, 7, 9, 8]
    for i, rec in enumerate(recs):
        back = r.record(i)
        for s in FRAME_FIELDS + SEQUENCE_FIELDS:
            np.testing.assert_array_equal(getattr(back, s.key), getattr(rec, s.key), s.key)
            assert getattr(back, s.key).dtype == getattr(rec, s.key).dtype
        for k in ("caption", "instruction", "category", "task", "grasp_label", "seed", "joint"):
            assert getattr(back, k) == getattr(rec, k)
    assert r.rejected() == rej
    assert r.attrs["schema_version"] == SCHEMA_VERSION and r.attrs["note"] == "x"
    assert json.loads(r.attrs["joint_names"]) == ["hinge"]
    assert not [p for p in os.listdir(tmp_path / "a") if p != "s.h5"]  # no temporary left


def test_empty_shard_and_mixed_joint_counts(tmp_path):
    write_shard(tmp_path / "e.h5", [], [RejectedAttempt("diverged", 1, "open", 0)])
    r = ShardReader(tmp_path / "e.h5")
    assert len(r) == 0 and len(r.rejected()) == 1
    mixed = _records(2) + _records(1, category="eyeglasses")
    with pytest.raises(InvalidArgumentError, match="joint counts"):
        write_shard(tmp_path / "m.h5", mixed)
    assert not (tmp_path / "m.h5").exists()


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    import haoi_envs.data.shard as shard

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(shard, "_write_contents", boom)
    with pytest.raises(OSError, match="disk full"):
        write_shard(tmp_path / "x.h5", _records(1))
    assert os.listdir(tmp_path) == []


def test_damaged_and_foreign_shards_are_named(tmp_path):
    path = tmp_path / "s.h5"
    write_shard(path, _records(2))
    data = bytearray(path.read_bytes())
    path.write_bytes(bytes(data[: len(data) // 3]))  # truncated
    with pytest.raises(CorruptShardError) as e:
        ShardReader(path).read(1)
    assert str(path) in str(e.value)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(CorruptShardError, match=r"junk\.h5"):
        ShardReader(junk)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(SchemaVersionError, match=r"other\.h5") as e:
        ShardReader(tmp_path / "other.h5")
    assert e.value.found == SCHEMA_VERSION + 1
    with h5py.File(tmp_path / "empty.h5", "w") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION
    with pytest.raises(CorruptShardError, match="missing or unreadable"):
        ShardReader(tmp_path / "empty.h5")


def test_atomic_json_replaces_whole_file(tmp_path):
    p = tmp_path / "m.json"
    atomic_write_json(p, {"a": 1})
    atomic_write_json(p, {"b": [1, 2]})
    assert json.loads(p.read_text()) == {"b": [1, 2]}
    assert os.listdir(tmp_path) == ["m.json"]


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 10, 40])
def test_split_counts_partition(n):
    tr, va, te = split_counts(n)
    assert tr + va + te == n and min(tr, va, te) >= 0
    if n >= 3:
        assert tr >= 1 and va >= 1 and te >= 1
    if n == 40:
        assert (tr, va, te) == (32, 4, 4)


def test_splits_are_disjoint_seeded_and_by_instance():
    a = assign_splits("laptop", range(40), seed=3)
    b = assign_splits("laptop", range(40), seed=3)
    c = assign_splits("laptop", range(40), seed=4)
    d = assign_splits("box", range(40), seed=3)
    assert a == b and a != c and a != d
    sets = [set(a[s]) for s in ("train", "val", "test")]
    assert set().union(*sets) == set(range(40))
    assert sum(len(s) for s in sets) == 40
    assert not sets[0] & sets[2] and not sets[0] & sets[1] and not sets[1] & sets[2]
    with pytest.raises(InvalidArgumentError, match="sum"):
        split_counts(5, (0.5, 0.5, 0.5))


def _entry(**kw):
    base = dict(file="laptop/laptop-000.h5", category="laptop", instance=0, variant="default",
                split="train", sha256="0" * 64, bytes=10, num_sequences=6, num_frames=600,
                num_rejected=2, rejected_by_reason={"penetration": 2}, num_captions=6,
                fingerprint="f")  # fmt: skip
    base.update(kw)
    return ShardEntry(**base)


def test_manifest_round_trip_and_stats(tmp_path):
    shards = (_entry(), _entry(file="b", instance=1, split="test", num_sequences=4,
                               num_frames=300, num_rejected=0, rejected_by_reason={}))  # fmt: skip
    stats = category_stats(shards)
    m = Manifest(SCHEMA_VERSION, {"seed": 1}, {"laptop": {"train": [0], "test": [1]}}, shards,
                 stats)  # fmt: skip
    save_manifest(tmp_path, m)
    back = load_manifest(tmp_path)
    assert back.shards == shards and back.splits == m.splits and back.build == {"seed": 1}
    s = back.stats["laptop"]
    assert s["instances"] == 2 and s["sequences"] == 10 and s["attempts"] == 12
    assert s["rejected_by_reason"]["penetration"] == 2 and s["acceptance_rate"] == round(10 / 12, 4)
    assert s["mean_frames"] == 90.0 and s["splits"] == {"train": 1, "val": 0, "test": 1}
    assert back.stats["total"]["sequences"] == 10
    assert [e.instance for e in back.shards_of("test")] == [1]
    table = format_stats_table(back.stats)
    assert "laptop" in table and "total" in table and "penetration 2" in table


def test_manifest_errors(tmp_path):
    with pytest.raises(DatasetError, match="not a HAOI-Lang dataset"):
        load_manifest(tmp_path)
    (tmp_path / MANIFEST_NAME).write_text(json.dumps({"schema_version": 99, "shards": []}))
    with pytest.raises(SchemaVersionError, match="99"):
        load_manifest(tmp_path)
    (tmp_path / MANIFEST_NAME).write_text("{broken")
    with pytest.raises(DatasetError, match="cannot read"):
        load_manifest(tmp_path)
