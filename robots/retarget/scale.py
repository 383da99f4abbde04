"""Human-to-robot scale: the hand scaled about its wrist, calibrated from bone lengths or fitted
by the solver's keypoint error."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize_scalar

from robots.retarget.errors import RetargetInputError

if TYPE_CHECKING:
    from robots.retarget.frame_solver import FrameSolver

FIT_SCALE_RANGE = (0.85, 1.15)
"""``scale_method="fit"`` searches this range of factors around the bone-length scale."""
FIT_EVALUATIONS = 10
"""Most cost evaluations of ``scale_method="fit"`` (bounded Brent search)."""
FIT_ITERS = 25
"""Cold-start iterations per subsampled frame when fitting the scale."""
FIT_TOLERANCE = 1e-3
"""Bracket width at which the fit stops, as a fraction of the bone-length scale."""

KEYPOINT_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19,
)  # fmt: skip
"""Parent of each MANO-21 keypoint (-1 for the wrist): each finger is a chain from the wrist."""


def bone_lengths(keypoints: np.ndarray) -> np.ndarray:
    """Lengths of the 20 bones (keypoint to parent), MANO-21 order of the child.

    Args:
        keypoints: (..., 21, 3) keypoints, metres.

    Returns:
        (..., 20) lengths, metres.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    parents = np.asarray(KEYPOINT_PARENTS[1:])
    return np.linalg.norm(kp[..., 1:, :] - kp[..., parents, :], axis=-1)


def calibrate_scale(human_keypoints: np.ndarray, robot_keypoints: np.ndarray) -> float:
    """Least-squares ratio of the robot's bone lengths to the human's.

    The human bone lengths are the per-bone medians over the frames (robust to noisy frames);
    the scale ``s`` minimises ``sum_b (L_robot,b - s L_human,b)^2`` over the 20 bones.

    Args:
        human_keypoints: (T, 21, 3) or (21, 3) keypoints of valid frames, metres.
        robot_keypoints: (21, 3) robot keypoints at rest, metres.

    Returns:
        The scale (robot length per human length).

    Raises:
        RetargetInputError: if the human keypoints give no usable bone length.
    """
    lengths = bone_lengths(np.asarray(human_keypoints, dtype=np.float64).reshape(-1, 21, 3))
    lengths = np.where(np.isfinite(lengths), lengths, np.nan)
    finite_bones = np.isfinite(lengths).any(axis=0)
    human = np.full(20, np.nan)
    if finite_bones.any():
        human[finite_bones] = np.nanmedian(lengths[:, finite_bones], axis=0)
    robot = bone_lengths(robot_keypoints)
    ok = np.isfinite(human) & (human > 1e-6)
    if not ok.any():
        raise RetargetInputError(
            "cannot calibrate the human-to-robot scale: no finite, non-zero bone length in the "
            "keypoints; give RetargetConfig(scale=...) or valid keypoints"
        )
    return float(robot[ok] @ human[ok] / (human[ok] @ human[ok]))


def scaled_targets(keypoints: np.ndarray, scale: float) -> np.ndarray:
    """Targets ``w + s (k - w)``: the hand scaled about its wrist.

    Args:
        keypoints: (T, 21, 3) world-frame keypoints, metres.
        scale: human-to-robot scale.

    Returns:
        (T, 21, 3) targets, metres.
    """
    wrist = keypoints[:, :1]
    return wrist + scale * (keypoints - wrist)


def fit_scale(solver: FrameSolver, keypoints: np.ndarray, scale0: float, frames: int) -> float:
    """The scale whose targets the solver reaches best (``scale_method="fit"``).

    The cost of a scale is the mean keypoint error, after a cold start of :data:`FIT_ITERS`
    steps, over ``frames`` frames subsampled evenly; it is minimised over
    :data:`FIT_SCALE_RANGE` times ``scale0`` by ``scipy.optimize.minimize_scalar`` (bounded),
    with at most :data:`FIT_EVALUATIONS` evaluations. The solver is reset afterwards (the next
    frame is a cold start).

    Args:
        solver: the frame solver (its model and limits decide what is reachable).
        keypoints: (T, 21, 3) valid world-frame keypoints, metres.
        scale0: the bone-length scale (:func:`calibrate_scale`).
        frames: frames subsampled.

    Returns:
        The fitted scale.
    """
    idx = np.unique(np.linspace(0, len(keypoints) - 1, frames).round().astype(int))
    sample = keypoints[idx]

    def cost(s: float) -> float:
        errs = [solver.cold_error(t, FIT_ITERS) for t in scaled_targets(sample, s)]
        kept = [e for e in errs if e is not None]
        return float(np.mean(kept)) if kept else float("inf")

    lo, hi = scale0 * FIT_SCALE_RANGE[0], scale0 * FIT_SCALE_RANGE[1]
    try:
        res = minimize_scalar(
            cost,
            bounds=(lo, hi),
            method="bounded",
            options={"maxiter": FIT_EVALUATIONS, "xatol": FIT_TOLERANCE * scale0},
        )
    finally:
        solver.reset()
    return float(res.x)
