"""The projected build comes from a real sample build and predicts the build it projects."""

from __future__ import annotations

from dataclasses import replace

import pytest
from test_tokenizer_fixtures import FAKE_GENERATOR

from haoi_envs.data.build import BuildConfig, build_dataset
from haoi_envs.data.estimate import estimate_build, format_estimate


def test_estimate_predicts_the_build_it_projects(tmp_path):
    cfg = BuildConfig(
        out=str(tmp_path / "full"),
        categories=("laptop", "box"),
        instances_per_category=3,
        grasps_per_instance=4,
        frames=6,
        seed=5,
        generator=FAKE_GENERATOR,
    )
    rows = estimate_build(cfg, sample_grasps=4)
    assert not (tmp_path / "full").exists(), "an estimate must not build the dataset"
    assert [r.category for r in rows] == ["laptop", "box"]
    manifest = build_dataset(cfg, progress=False)
    for r in rows:
        real = manifest.stats[r.category]
        assert r.attempts == real["attempts"]
        assert 0.0 <= r.acceptance <= 1.0
        assert r.sequences == pytest.approx(real["sequences"], rel=0.5)
        assert r.sequences * r.bytes_per_sequence == pytest.approx(real["bytes"], rel=0.5)
    text = format_estimate(rows, 2)
    assert "projected with 2 worker(s)" in text and "laptop" in text and "box" in text


def test_a_twice_larger_build_projects_twice_the_attempts_and_sequences(tmp_path):
    cfg = BuildConfig(
        out=str(tmp_path / "never"),
        categories=("laptop",),
        instances_per_category=10,
        grasps_per_instance=50,
        workers=1,
        generator=FAKE_GENERATOR,
    )
    (one,) = estimate_build(cfg, sample_grasps=3)
    assert one.sample_attempts == 3 and one.attempts == 500
    (held_out,) = estimate_build(replace(cfg, splits=("test",)), sample_grasps=3)
    assert held_out.attempts == 50  # round(0.1 * 10) test instance, 50 grasps
    bigger = replace(cfg, instances_per_category=20)
    (two,) = estimate_build(bigger, sample_grasps=3)
    assert two.attempts == 2 * one.attempts
    assert two.sequences == pytest.approx(2 * one.sequences, rel=0.2)
