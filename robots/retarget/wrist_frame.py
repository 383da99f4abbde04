"""The wrist frame built from hand keypoints (its hinge angles: :mod:`robots.shadow.wrist_pose`)."""

from __future__ import annotations

import numpy as np

WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP = 0, 5, 9, 13
"""MANO-21 keypoints that define the wrist frame (all rigid with the Shadow's palm)."""


def wrist_frame(keypoints: np.ndarray) -> np.ndarray:
    """Rotation of the hand frame built from keypoints.

    x points from the wrist (0) to the middle knuckle (9); z is the dorsal normal of the plane
    spanned by x and the ring-to-index knuckle direction (13 -> 5); y = z x x points toward the
    thumb (right hand). This is the MANO-like hand frame of ``haoi_envs.constants``.

    Args:
        keypoints: (..., 21, 3) keypoints, metres.

    Returns:
        (..., 3, 3) rotation matrices whose columns are the frame's x, y, z axes in the input
        frame; NaN where the keypoints are degenerate (coincident or collinear) or missing.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    x = kp[..., MIDDLE_MCP, :] - kp[..., WRIST, :]
    across = kp[..., INDEX_MCP, :] - kp[..., RING_MCP, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        x = x / np.linalg.norm(x, axis=-1, keepdims=True)
        z = np.cross(x, across)
        z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    frame = np.stack([x, y, z], axis=-1)
    bad = ~np.isfinite(frame).all(axis=(-2, -1))
    frame[bad] = np.nan
    return frame
