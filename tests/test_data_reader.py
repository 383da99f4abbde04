"""The reader: HaoiLangDataset items, splits, categories, collate padding, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from haoi_envs.data.build import BuildConfig, build_dataset
from haoi_envs.data.dataset import JOINT_MASK, HaoiLangDataset, collate
from haoi_envs.data.errors import CorruptShardError, DatasetError, SchemaVersionError
from haoi_envs.data.manifest import MANIFEST_NAME
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("haoi")
    cfg = BuildConfig(out=str(out), categories=("laptop", "eyeglasses"), instances_per_category=4,
                      grasps_per_instance=8, frames=6, seed=2,
                      generator="test_data_fakes:fake_generator")  # fmt: skip
    build_dataset(cfg, progress=False)
    return out


def test_splits_partition_the_sequences_by_instance(root):
    sets = {s: HaoiLangDataset(root, split=s) for s in ("train", "val", "test")}
    total = HaoiLangDataset(root, split=None)
    assert sum(len(d) for d in sets.values()) == len(total) == 8 * 6
    seen = {}
    for split, ds in sets.items():
        keys = {(ds[i]["category"], ds[i]["instance"]) for i in range(len(ds))}
        for k in keys:
            assert k not in seen, f"instance {k} in both {seen.get(k)} and {split}"
            seen[k] = split
    assert {k for k, v in seen.items() if v == "test"}.isdisjoint(
        {k for k, v in seen.items() if v == "train"}
    )
    assert len(seen) == 8


def test_items_are_tensors_and_strings(root):
    ds = HaoiLangDataset(root, split="train", categories=["laptop"])
    item = ds[0]
    T = item["num_frames"]
    assert item["keypoints"].shape == (T, 21, 3) and item["keypoints"].dtype == torch.float32
    assert item["hand_pose"].shape == (T, 45) and item["hand_qpos"].shape == (T, 27)
    assert item["object_q"].shape == (T, 1) and item["contacts"].dtype == torch.int32
    assert item["start"].shape == (1,) and item["grasp_point"].shape == (3,)
    assert isinstance(item["caption"], str) and isinstance(item["instruction"], str)
    assert item["category"] == "laptop" and isinstance(item["instance"], int)
    assert ds.caption(0) == item["caption"]
    rec = ds.record(0)
    np.testing.assert_array_equal(rec.keypoints, item["keypoints"].numpy())
    assert ds[-1]["caption"] == ds[len(ds) - 1]["caption"]
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_collate_pads_frames_and_joints_with_masks(root):
    ds = HaoiLangDataset(root, split=None)
    lap = [i for i in range(len(ds)) if ds[i]["category"] == "laptop"][:2]
    eye = [i for i in range(len(ds)) if ds[i]["category"] == "eyeglasses"][:1]
    items = [ds[i] for i in lap + eye]
    lengths = [it["num_frames"] for it in items]
    assert len(set(lengths)) > 1  # the fake sequences differ in length
    b = collate(items)
    T = max(lengths)
    assert b["keypoints"].shape == (3, T, 21, 3) and b["mask"].shape == (3, T)
    assert b["object_q"].shape == (3, T, 2) and b[JOINT_MASK].tolist() == [
        [True, False], [True, False], [True, True]]  # fmt: skip
    for k, it in enumerate(items):
        n = it["num_frames"]
        assert b["mask"][k].sum() == n
        torch.testing.assert_close(b["hand_pose"][k, :n], it["hand_pose"])
        assert torch.all(b["hand_pose"][k, n:] == 0)
        torch.testing.assert_close(b["object_q"][k, :n, : it["object_q"].shape[1]], it["object_q"])
    assert b["caption"] == [it["caption"] for it in items]
    assert b["num_frames"].tolist() == lengths and b["seed"].dtype == torch.int64
    with pytest.raises(InvalidArgumentError):
        collate([])


def test_dataloader_with_workers(root):
    ds = HaoiLangDataset(root, split="train")
    loader = DataLoader(ds, batch_size=5, collate_fn=collate, num_workers=2, shuffle=False)
    n = 0
    for b in loader:
        assert b["mask"].any(dim=1).all()
        n += b["mask"].shape[0]
    assert n == len(ds)


def test_category_filter_and_bad_choices(root):
    ds = HaoiLangDataset(root, split=None, categories="eyeglasses")
    assert {ds[i]["category"] for i in range(len(ds))} == {"eyeglasses"}
    assert len(HaoiLangDataset(root, split=None, categories=["box"])) == 0
    with pytest.raises(InvalidChoiceError, match="split"):
        HaoiLangDataset(root, split="training")
    with pytest.raises(InvalidChoiceError, match="Did you mean 'laptop'"):
        HaoiLangDataset(root, categories=["laptops"])
    with pytest.raises(DatasetError, match="not a HAOI-Lang dataset"):
        HaoiLangDataset(root / "nowhere")


def test_damaged_shard_and_schema_mismatch(root, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    m = json.loads((copy / MANIFEST_NAME).read_text())
    victim = m["shards"][0]["file"]
    raw = bytearray((copy / victim).read_bytes())
    raw[-100] ^= 0x01
    (copy / victim).write_bytes(bytes(raw))
    with pytest.raises(CorruptShardError, match=victim.split("/")[-1]):
        HaoiLangDataset(copy, split=None)
    (copy / victim).unlink()
    with pytest.raises(CorruptShardError, match="missing"):
        HaoiLangDataset(copy, split=None)
    m["schema_version"] = 0
    (copy / MANIFEST_NAME).write_text(json.dumps(m))
    with pytest.raises(SchemaVersionError, match="rebuild the dataset"):
        HaoiLangDataset(copy)
