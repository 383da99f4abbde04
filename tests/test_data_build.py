"""The dataset build: shards per instance, manifest, resume, damage, workers, Ray, failures."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from haoi_envs.data.build import (
    BuildConfig,
    Unit,
    build_dataset,
    init_local_ray,
    plan_units,
    require_ray,
    sidecar_path,
)
from haoi_envs.data.errors import (
    BuildMismatchError,
    DatasetError,
    OptionalDependencyError,
)
from haoi_envs.data.manifest import load_manifest
from haoi_envs.data.shard import ShardReader, sha256_file
from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError

GEN = "test_data_fakes:fake_generator"


def config(out, **kw) -> BuildConfig:
    args = dict(out=str(out), categories=("laptop", "box"), instances_per_category=3,
                grasps_per_instance=8, frames=6, seed=5, generator=GEN)  # fmt: skip
    args.update(kw)
    return BuildConfig(**args)


def _snapshot(out):
    files = {}
    for d, _, names in os.walk(out):
        for n in names:
            p = os.path.join(d, n)
            files[os.path.relpath(p, out)] = (os.path.getmtime(p), os.path.getsize(p))
    return files


def test_build_writes_shards_manifest_and_stats(tmp_path):
    m = build_dataset(config(tmp_path), progress=False)
    assert [s.file for s in m.shards] == [u.shard_file for u in plan_units(config(tmp_path))]
    assert len(m.shards) == 6
    for s in m.shards:
        path = tmp_path / s.file
        assert sha256_file(path) == s.sha256 and os.path.getsize(path) == s.bytes
        r = ShardReader(path)
        assert len(r) == s.num_sequences == 6 and s.num_rejected == 2
        assert {r.record(i).instance for i in range(len(r))} == {s.instance}
        side = json.loads(open(sidecar_path(str(path))).read())
        assert side["sha256"] == s.sha256
    st = m.stats["laptop"]
    assert st["instances"] == 3 and st["sequences"] == 18 and st["rejected"] == 6
    assert st["acceptance_rate"] == 0.75 and st["captions"] >= 17
    assert sum(st["rejected_by_reason"].values()) == 6
    assert m.stats["total"]["sequences"] == 36
    on_disk = load_manifest(tmp_path)
    assert on_disk.shards == m.shards and on_disk.build["complete"] is True
    # Splits: every built instance in exactly one split; shards carry their instance's split.
    for c in ("laptop", "box"):
        sp = on_disk.splits[c]
        assert sorted(sp["train"] + sp["val"] + sp["test"]) == [0, 1, 2]
        assert all(len(sp[k]) == 1 for k in ("train", "val", "test"))
        for s in on_disk.shards_of(None, [c]):
            assert s.instance in sp[s.split]
    assert not [f for f in _snapshot(tmp_path) if ".tmp-" in f or f.endswith(".lock")]


def test_rerun_skips_complete_shards(tmp_path):
    calls = tmp_path / "calls"
    cfg = config(tmp_path / "d", options={"calls_dir": str(calls)})
    build_dataset(cfg, progress=False)
    assert len(os.listdir(calls)) == 6
    shards_before = {k: v for k, v in _snapshot(tmp_path / "d").items() if k.endswith(".h5")}
    build_dataset(cfg, progress=False)
    assert len(os.listdir(calls)) == 6  # nothing regenerated
    shards_after = {k: v for k, v in _snapshot(tmp_path / "d").items() if k.endswith(".h5")}
    assert shards_after == shards_before


def test_interrupted_build_resumes_without_duplicates(tmp_path):
    out = tmp_path / "d"
    calls = tmp_path / "calls"
    flag = tmp_path / "interrupt"
    flag.touch()
    opts = {"interrupt_instance": 2, "interrupt_flag": str(flag), "calls_dir": str(calls)}
    with pytest.raises(KeyboardInterrupt):
        build_dataset(config(out, options=opts), progress=False)
    assert not (out / "manifest.json").exists()
    done = sorted(f for f in _snapshot(out) if f.endswith(".h5"))
    assert done == ["laptop/laptop-000.h5", "laptop/laptop-001.h5"]
    # A crash mid-write leaves a temporary file; a crash between shard and sidecar leaves a
    # shard without its sidecar. Both are cleaned up or redone on resume.
    (out / "laptop" / ".laptop-002.h5.tmp-999-deadbeef").write_bytes(b"partial")
    os.remove(sidecar_path(str(out / "laptop" / "laptop-001.h5")))
    before = _snapshot(out)["laptop/laptop-000.h5"]
    n_calls = len(os.listdir(calls))
    flag.unlink()
    m = build_dataset(config(out, options=opts), progress=False)
    assert len(os.listdir(calls)) - n_calls == 5  # 001 redone, 002 and the three box units
    assert _snapshot(out)["laptop/laptop-000.h5"] == before
    files = sorted(f for f in _snapshot(out) if f.endswith(".h5"))
    assert files == sorted(s.file for s in m.shards) and len(files) == 6
    assert not [f for f in _snapshot(out) if ".tmp-" in f]
    for s in m.shards:
        assert sha256_file(out / s.file) == s.sha256


def test_damaged_shard_is_rebuilt(tmp_path, caplog):
    cfg = config(tmp_path, categories=("laptop",))
    m = build_dataset(cfg, progress=False)
    p = tmp_path / m.shards[1].file
    raw = bytearray(p.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    p.write_bytes(bytes(raw))
    m2 = build_dataset(cfg, progress=False)
    assert "rebuilding damaged shard" in caplog.text
    assert m2.shards[1].sha256 == m.shards[1].sha256  # deterministic rebuild
    assert sha256_file(p) == m.shards[1].sha256


def test_other_arguments_are_refused_unless_overwrite(tmp_path):
    build_dataset(config(tmp_path, categories=("box",)), progress=False)
    with pytest.raises(BuildMismatchError, match="other arguments"):
        build_dataset(config(tmp_path, categories=("box",), seed=6), progress=False)
    m = build_dataset(config(tmp_path, categories=("box",), seed=6), progress=False,
                      overwrite=True)  # fmt: skip
    assert m.build["seed"] == 6 and len(m.shards) == 3


def test_more_instances_extend_a_build(tmp_path):
    build_dataset(config(tmp_path, categories=("box",), instances_per_category=2), progress=False)
    m = build_dataset(config(tmp_path, categories=("box",), instances_per_category=4),
                      progress=False)  # fmt: skip
    assert [s.instance for s in m.shards] == [0, 1, 2, 3]


def test_a_split_only_build_holds_the_full_builds_instances_of_that_split(tmp_path):
    full = build_dataset(config(tmp_path / "full", instances_per_category=10), progress=False)
    only = build_dataset(
        config(tmp_path / "test", instances_per_category=10, grasps_per_instance=12,
               splits=("test",)),
        progress=False,
    )  # fmt: skip
    for c in ("laptop", "box"):
        test = full.splits[c]["test"]
        assert test and only.splits[c] == {"train": [], "val": [], "test": test}
        assert sorted(s.instance for s in only.shards_of(None, [c])) == test
        assert {s.split for s in only.shards_of(None, [c])} == {"test"}
    assert {s.num_sequences + s.num_rejected for s in only.shards} == {12}
    both = plan_units(config("x", instances_per_category=10, splits=("val", "test")))
    assert {(u.category, u.instance) for u in both} == {
        (c, i) for c in ("laptop", "box") for k in ("val", "test") for i in full.splits[c][k]
    }
    with pytest.raises(InvalidChoiceError, match="Did you mean 'test'"):
        config("x", splits=("tset",))
    with pytest.raises(InvalidArgumentError, match="at least one split"):
        config("x", splits=())


def test_failed_units_are_reported_and_the_rest_kept(tmp_path):
    cfg = config(tmp_path, categories=("laptop",), options={"fail_instances": [1]})
    with pytest.raises(DatasetError, match=r"1 of 3 units failed: laptop/laptop-001.h5"):
        build_dataset(cfg, progress=False)
    m = load_manifest(tmp_path)
    assert m.build["complete"] is False and m.build["failed"] == ["laptop/laptop-001.h5"]
    assert [s.instance for s in m.shards] == [0, 2]


def test_parallel_workers_match_serial(tmp_path):
    serial = build_dataset(config(tmp_path / "a"), progress=False)
    par = build_dataset(config(tmp_path / "b", workers=2), progress=False)
    assert [s.sha256 for s in serial.shards] != []
    for a, b in zip(serial.shards, par.shards, strict=True):
        assert (a.file, a.num_sequences, a.fingerprint) == (b.file, b.num_sequences, b.fingerprint)
        ra, rb = ShardReader(tmp_path / "a" / a.file), ShardReader(tmp_path / "b" / b.file)
        assert [ra.text("caption", i) for i in range(len(ra))] == [
            rb.text("caption", i) for i in range(len(rb))
        ]


def test_a_running_build_locks_its_directory(tmp_path):
    (tmp_path / ".build.lock").write_text(str(os.getppid()))
    with pytest.raises(DatasetError, match="another build"):
        build_dataset(config(tmp_path), progress=False)
    (tmp_path / ".build.lock").write_text("999999999")  # stale: no such process
    build_dataset(config(tmp_path, categories=("box",), instances_per_category=1), progress=False)
    assert not (tmp_path / ".build.lock").exists()


def test_config_validation():
    with pytest.raises(InvalidChoiceError, match="Did you mean 'laptop'"):
        BuildConfig(out="x", categories=("laptpo",))
    with pytest.raises(InvalidChoiceError, match="backend"):
        BuildConfig(out="x", backend="slurm")
    with pytest.raises(InvalidArgumentError, match="grasps_per_instance"):
        BuildConfig(out="x", grasps_per_instance=0)
    with pytest.raises(InvalidArgumentError, match="generator"):
        build_dataset(BuildConfig(out="x", generator="nope_module:f"), progress=False)
    assert Unit("cabinet", 7, "drawer").shard_file == "cabinet/cabinet-007-drawer.h5"
    assert Unit("box", 7).seed(1) != Unit("box", 8).seed(1)


def _has_ray() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def test_ray_backend_without_ray_is_a_clear_error(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail, as when absent
    with pytest.raises(OptionalDependencyError, match=r"pip install 'haoi\[ray\]'"):
        require_ray()
    with pytest.raises(OptionalDependencyError, match="--backend ray"):
        build_dataset(config(tmp_path, backend="ray"), progress=False)
    assert not any(tmp_path.iterdir())  # refused before any work


@pytest.mark.skipif(not _has_ray(), reason="ray is not installed")
def test_ray_backend_builds_the_same_dataset(tmp_path):
    local = build_dataset(config(tmp_path / "a", categories=("box",)), progress=False)
    import tempfile

    import ray

    # A private, short session directory: no clash with another Ray on this machine, and the
    # socket paths stay under the Unix limit.
    ray_tmp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    init_local_ray(2, temp_dir=ray_tmp)
    try:
        ray_m = build_dataset(config(tmp_path / "b", categories=("box",), backend="ray",
                                     workers=2), progress=False)  # fmt: skip
    finally:
        ray.shutdown()
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert [s.sha256 for s in local.shards] == [s.sha256 for s in ray_m.shards]
    assert [s.num_sequences for s in local.shards] == [s.num_sequences for s in ray_m.shards]


def test_variants_build_one_shard_per_variant_of_categories_that_have_them():
    from haoi_envs.data.build import plan_units

    cfg = BuildConfig(out="x", categories=("cabinet", "laptop"), instances_per_category=2,
                      variants=("door", "drawer"))  # fmt: skip
    files = [u.shard_file for u in plan_units(cfg)]
    assert files == ["cabinet/cabinet-000-door.h5", "cabinet/cabinet-000-drawer.h5",
                     "cabinet/cabinet-001-door.h5", "cabinet/cabinet-001-drawer.h5",
                     "laptop/laptop-000.h5", "laptop/laptop-001.h5"]  # fmt: skip


def test_generators_carry_their_version_and_options_are_checked(tmp_path):
    from haoi_envs.data.build import UnitGenerator, resolve_generator
    from haoi_envs.data.synthesis import synthesize_unit
    from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError

    gen = resolve_generator("haoi_envs.data.synthesis:synthesize_unit")
    assert isinstance(gen, UnitGenerator) and gen.version == "2" and gen is synthesize_unit
    assert "sequences" in (synthesize_unit.__doc__ or "")
    with pytest.raises(InvalidArgumentError, match="has no version string"):
        resolve_generator("os.path:join")
    cfg = config(tmp_path, categories=("laptop",), options={"hand_shape_stdd": 0.0})
    from haoi_envs.data.build import plan_units

    with pytest.raises(
        InvalidChoiceError,
        match=r"unknown synthesis option 'hand_shape_stdd'.*Did you mean 'hand_shape_std'",
    ):
        synthesize_unit(plan_units(cfg)[0], cfg)
