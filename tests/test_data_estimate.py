"""The projected build time comes from a real sample build, scaled by the requested size."""

from __future__ import annotations

from haoi_envs.data.build import BuildConfig
from haoi_envs.data.estimate import estimate_build, format_estimate


def test_estimate_scales_the_sample(tmp_path):
    cfg = BuildConfig(out=str(tmp_path / "never"), categories=("laptop",),
                      instances_per_category=10, grasps_per_instance=50, workers=2)  # fmt: skip
    (row,) = estimate_build(cfg, sample_grasps=3)
    assert row.sample_attempts == 3 and row.attempts == 500
    assert row.seconds == row.sample_seconds / 3 * 500 / 2
    assert row.sequences == 500 * row.acceptance
    assert 0.0 <= row.acceptance <= 1.0
    assert not (tmp_path / "never").exists(), "an estimate must not build the dataset"
    text = format_estimate([row], 2)
    assert "projected with 2 worker(s)" in text and "laptop" in text
