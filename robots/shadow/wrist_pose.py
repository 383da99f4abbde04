"""The floating ShadowHand's wrist pose from its six wrist joints, and back.

The wrapper body carries slides ``wrist_tx/ty/tz`` along the world axes, then hinges
``wrist_rx/ry/rz`` about x, y and z in that order (:mod:`robots.shadow.hand_xml`), so the hand's
pose (at the hinge pivot, the wrist keypoint) is ``T = [Rx(rx) Ry(ry) Rz(rz), (tx, ty, tz)]``:
intrinsic XYZ Euler angles. The same six values are the wrist servos' targets, so these functions
work on joint values and on actuator targets alike.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

EULER_SEQUENCE = "XYZ"
"""scipy's name of the hinges' order: intrinsic rotations about x, then y, then z."""
GIMBAL_COS = 1e-6
"""Below this |cos(ry)| the x and z hinges are coaxial (gimbal lock): only rx + rz or rx - rz
is determined, and :func:`wrist_values` keeps the reference's rz."""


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


def wrist_pose(wrist: np.ndarray) -> np.ndarray:
    """The hand's pose from its wrist values.

    Args:
        wrist: (6,) ``(tx, ty, tz, rx, ry, rz)``, m and rad.

    Returns:
        (4, 4) the pose of the hinge pivot in the world, m.
    """
    w = np.asarray(wrist, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = rotation_xyz(w[3:6])
    out[:3, 3] = w[:3]
    return out


def wrist_values(pose: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The wrist values of a pose, the hinge angles nearest to ``near``'s.

    Args:
        pose: (4, 4) the pose of the hinge pivot in the world, m.
        near: (6,) wrist values whose angles the result stays close to: of the two Euler
            triples of the rotation (at gimbal lock, also the one with ``near``'s rz), each angle
            moved by whole turns to within pi of ``near``'s, the one nearer to it; m and rad.

    Returns:
        (6,) ``(tx, ty, tz, rx, ry, rz)``, m and rad.
    """
    ref = np.asarray(near, dtype=np.float64)[3:6]
    rot = np.asarray(pose, dtype=np.float64)[:3, :3]
    # scipy, not euler_xyz: at gimbal lock it still returns a triple that gives the rotation
    with warnings.catch_warnings():  # gimbal lock is handled below
        warnings.simplefilter("ignore", UserWarning)
        a, b, c = Rotation.from_matrix(rot).as_euler(EULER_SEQUENCE)
    triples = [np.array([a, b, c]), np.array([a + np.pi, np.pi - b, c + np.pi])]  # same R
    if abs(np.cos(b)) < GIMBAL_COS:  # rx and rz share an axis: keep rz, give rx the rest
        for sign in (1.0, -1.0):
            t = np.array([a + sign * (c - ref[2]), b, ref[2]])
            if np.allclose(rotation_xyz(t), rot, atol=1e-6):
                triples.append(t)
    best = None
    for euler in triples:
        euler = ref + (euler - ref + np.pi) % (2 * np.pi) - np.pi
        if best is None or np.abs(euler - ref).sum() < np.abs(best - ref).sum():
            best = euler
    return np.concatenate([np.asarray(pose, dtype=np.float64)[:3, 3], best])


def carry_wrist(wrist: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """Moves the hand rigidly by a world motion.

    Args:
        wrist: (6,) wrist values, m and rad.
        motion: (4, 4) the rigid motion applied in the world frame (e.g. a part's pose after a
            joint change times the inverse of its pose before).

    Returns:
        (6,) the wrist values of ``motion @ wrist_pose(wrist)``, angles near ``wrist``'s.
    """
    return wrist_values(np.asarray(motion) @ wrist_pose(wrist), wrist)
