"""The wrist frame built from hand keypoints, and the Euler angles of the wrist base."""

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


def euler_xyz(rotation: np.ndarray) -> np.ndarray:
    """Angles ``(a, b, c)`` with ``rotation = Rx(a) @ Ry(b) @ Rz(c)``, b in [-pi/2, pi/2].

    These are the wrist hinge angles (``wrist_rx``, ``wrist_ry``, ``wrist_rz``) that give the
    ShadowHand wrapper body a world orientation ``rotation``.

    Args:
        rotation: (3, 3) rotation matrix.

    Returns:
        (3,) angles, radians.
    """
    r = np.asarray(rotation, dtype=np.float64)
    b = np.arcsin(np.clip(r[0, 2], -1.0, 1.0))
    a = np.arctan2(-r[1, 2], r[2, 2])
    c = np.arctan2(-r[0, 1], r[0, 0])
    return np.array([a, b, c])


def rotation_xyz(angles: np.ndarray) -> np.ndarray:
    """``Rx(a) @ Ry(b) @ Rz(c)`` for angles ``(a, b, c)`` in radians; (3, 3)."""
    a, b, c = np.asarray(angles, dtype=np.float64)
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz
