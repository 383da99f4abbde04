"""Text tables of retargeting errors."""

from __future__ import annotations

from robots.retarget.result import RetargetResult


def error_table(result: RetargetResult) -> str:
    """Per-group keypoint error table (millimetres) with a summary line.

    Args:
        result: a retargeting result.

    Returns:
        Multi-line text: one row per keypoint group and one for all keypoints.
    """
    rows = [f"{'group':<14}{'mean mm':>9}{'p95 mm':>9}{'max mm':>9}"]
    for name, e in result.group_errors().items():
        rows.append(
            f"{name:<14}{1e3 * e['mean']:>9.2f}{1e3 * e['p95']:>9.2f}{1e3 * e['max']:>9.2f}"
        )
    rows.append(
        f"{result.num_frames} frames ({int(result.held.sum())} held, "
        f"{int(result.invalid.sum())} invalid), scale {result.scale:.3f}, "
        f"{result.ms_per_frame:.3f} ms/frame, {result.iterations.mean():.2f} iterations/frame"
    )
    return "\n".join(rows)
