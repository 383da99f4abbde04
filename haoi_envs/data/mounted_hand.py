"""The MANO-like hand on a rotated mount, so the first wrist hinge turns about an object joint axis.

The hand's wrist is three slides along its parent frame's axes and hinges x, y, z in that order
(``R = Rx(a) Ry(b) Rz(c)``). Driving a grasped part about an arbitrary axis with that chain passes
near its Euler singularity (contact-physics notes: "align the first with the object's joint
axis per sequence"). Mounting the hand under a fixed body whose x axis is the joint axis ``u``
turns a rotation by ``delta`` about ``u`` into ``a += delta`` exactly:
``Rot(u, delta) M R(a, b, c) = M R(a + delta, b, c)`` for the mount rotation ``M`` (``M e_x = u``).

Recorded data always uses the canonical (unmounted) hand: :func:`canonical_hand_qpos` converts.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from haoi_envs.envs.embodiment import Embodiment, HandNames
from haoi_envs.envs.mano_embodiment import hand_names
from haoi_envs.mjcf import MjcfFragment
from haoi_envs.scene import SceneElement, attach, compile_spec, compose_spec

MOUNT_BODY = "mount"


def mount_rotation(axis: np.ndarray, up_hint: np.ndarray | None = None) -> np.ndarray:
    """A rotation whose x axis is ``axis`` (its y and z complete a right-handed frame).

    Args:
        axis: (3,) the joint axis, object frame (normalised here).
        up_hint: (3,) direction the mount's z axis should lean toward (default world z, or world
            x when the axis is vertical).

    Returns:
        (3, 3) rotation matrix, columns = mount axes in the object frame.
    """
    x = np.asarray(axis, dtype=np.float64)
    x = x / np.linalg.norm(x)
    hint = np.array([0.0, 0.0, 1.0]) if up_hint is None else np.asarray(up_hint, np.float64)
    if abs(hint @ x) > 0.9:
        hint = np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    z = hint - x * (hint @ x)
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


class MountedManoEmbodiment(Embodiment):
    """The MANO-like hand under a fixed mount body at the origin with rotation ``mount``.

    Args:
        mount: (3, 3) mount rotation in the object frame.
        shape: (10,) hand shape parameters (``None``: the mean hand).
        prefix: name prefix of the hand's elements.
    """

    name = "MANO"

    def __init__(self, mount: np.ndarray, shape: np.ndarray | None = None, prefix: str = "hand/"):
        self.mount = np.asarray(mount, dtype=np.float64)
        self.shape = None if shape is None else np.asarray(shape, dtype=np.float64)
        self.prefix = prefix

    def build(self, obj: SceneElement | MjcfFragment) -> tuple[mujoco.MjModel, HandNames]:
        from haoi_envs.hand import build_hand_element

        element, hand = build_hand_element(shape=self.shape, prefix=self.prefix)
        scene = compose_spec([obj])
        mount = scene.worldbody.add_body(
            name=f"{self.prefix}{MOUNT_BODY}", pos=[0.0, 0.0, 0.0], quat=_quat_wxyz(self.mount)
        )
        attach(scene, element, body=mount)
        return compile_spec(scene), hand_names(hand)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def wrist_local(mount: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Mounted wrist joint values for a wrist pose in the object frame.

    Args:
        mount: (3, 3) mount rotation.
        pos: (3,) wrist position, object frame, m.
        rot: (3, 3) wrist (hand frame) orientation, object frame.

    Returns:
        (6,) slides (m, in the mount frame) then Euler-xyz hinges (rad).
    """
    s = mount.T @ np.asarray(pos, dtype=np.float64)
    R_local = mount.T @ np.asarray(rot, dtype=np.float64)
    return np.concatenate([s, Rotation.from_matrix(R_local).as_euler("XYZ")])


def euler_xyz_matrix(angles: np.ndarray) -> np.ndarray:
    """``Rx(a) Ry(b) Rz(c)`` for (..., 3) angles -> (..., 3, 3)."""
    return Rotation.from_euler("XYZ", np.asarray(angles, dtype=np.float64).reshape(-1, 3)
                               ).as_matrix().reshape(*np.shape(angles)[:-1], 3, 3)  # fmt: skip


def canonical_hand_qpos(mount: np.ndarray, qpos: np.ndarray) -> np.ndarray:
    """Hand joint values of the canonical (unmounted) hand with the same pose.

    Args:
        mount: (3, 3) mount rotation.
        qpos: (T, 27) mounted hand joints (slides, Euler hinges, 21 fingers).

    Returns:
        (T, 27) canonical hand joints: slides = wrist position in the object frame, hinges =
        Euler xyz of the wrist orientation (unwrapped over time), the same finger hinges.
    """
    q = np.asarray(qpos, dtype=np.float64)
    out = q.copy()
    out[:, :3] = q[:, :3] @ mount.T
    R = mount[None] @ euler_xyz_matrix(q[:, 3:6])
    out[:, 3:6] = np.unwrap(Rotation.from_matrix(R).as_euler("XYZ"), axis=0)
    return out
