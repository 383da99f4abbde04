"""Projecting the time and size of a dataset build from a small sample build, measured here.

The sample builds one instance of each requested category with a few grasps, in one process,
and times it. The projection scales the measured time per attempt by the requested attempts
(instances x grasps per category) and divides by the workers, assuming the build scales linearly
with workers (it is embarrassingly parallel by instance; worker start-up is included in the
sample's time). Sizes and accepted counts scale the same way with the measured acceptance.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, replace

from haoi_envs.data.build import BuildConfig, build_dataset, plan_units

SAMPLE_GRASPS = 20
"""Grasp attempts per category in the sample build."""


@dataclass(frozen=True)
class CategoryEstimate:
    """Measured sample and projection for one category.

    Attributes:
        category: the category.
        sample_attempts: attempts in the sample.
        sample_seconds: wall time of the sample build, s (one process).
        acceptance: accepted fraction in the sample.
        bytes_per_sequence: stored bytes per accepted sequence.
        attempts: attempts the full build makes.
        seconds: projected wall time of the full build's share, s (with the workers).
        sequences: projected accepted sequences.
    """

    category: str
    sample_attempts: int
    sample_seconds: float
    acceptance: float
    bytes_per_sequence: float
    attempts: int
    seconds: float
    sequences: float


def estimate_build(
    config: BuildConfig, sample_grasps: int = SAMPLE_GRASPS
) -> list[CategoryEstimate]:
    """Times a sample build and projects the full build of ``config``.

    Args:
        config: the full build's arguments (its ``out`` is not touched).
        sample_grasps: grasp attempts per category in the sample.

    Returns:
        One estimate per category of ``config``.
    """
    out = []
    workers = max(1, config.workers)
    for c in config.categories:
        with tempfile.TemporaryDirectory(prefix="haoi-estimate-") as tmp:
            sample = replace(
                config, out=tmp, categories=(c,), instances_per_category=1,
                grasps_per_instance=min(sample_grasps, config.grasps_per_instance), workers=1,
                backend="local", splits=None,
            )  # fmt: skip
            t = time.perf_counter()
            m = build_dataset(sample, progress=False)
            secs = time.perf_counter() - t
        st = m.stats[c]
        attempts = max(1, int(st["attempts"]))
        seqs = int(st["sequences"])
        built = {u.instance for u in plan_units(replace(config, categories=(c,)))}
        full_attempts = len(built) * config.grasps_per_instance
        out.append(
            CategoryEstimate(
                category=c,
                sample_attempts=attempts,
                sample_seconds=secs,
                acceptance=seqs / attempts,
                bytes_per_sequence=st["bytes"] / max(1, seqs),
                attempts=full_attempts,
                seconds=secs / attempts * full_attempts / workers,
                sequences=full_attempts * seqs / attempts,
            )
        )
    return out


def format_estimate(rows: list[CategoryEstimate], workers: int) -> str:
    """A table of the projection, with the totals."""
    lines = [
        f"{'category':<12}{'sample':>8}{'s':>7}{'accept':>8}{'attempts':>10}{'sequences':>11}"
        f"{'hours':>8}{'GB':>7}",
    ]
    for r in rows:
        gb = r.sequences * r.bytes_per_sequence / 1e9
        lines.append(
            f"{r.category:<12}{r.sample_attempts:>8}{r.sample_seconds:>7.1f}{r.acceptance:>8.2f}"
            f"{r.attempts:>10}{r.sequences:>11.0f}{r.seconds / 3600:>8.2f}{gb:>7.2f}"
        )
    secs = sum(r.seconds for r in rows)
    seqs = sum(r.sequences for r in rows)
    gb = sum(r.sequences * r.bytes_per_sequence for r in rows) / 1e9
    lines.append(
        f"projected with {workers} worker(s): {seqs:.0f} accepted sequences in {secs / 3600:.2f} h "
        f"({seqs / max(secs, 1e-9) * 60:.0f} per minute), {gb:.2f} GB"
    )
    return "\n".join(lines)
