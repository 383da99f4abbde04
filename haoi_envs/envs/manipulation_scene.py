"""A compiled scene of one articulated object and one hand, with fast accessors.

The object's canonical frame is the world frame: its base is fixed at the origin and stands on the
floor (z = 0). All positions returned here are therefore in the object frame, metres.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from haoi_envs.envs.embodiment import Embodiment, HandNames
from haoi_envs.mjcf import OBJECT_PREFIX
from haoi_envs.model_names import name_ids as _ids

APPROACH_STANDOFF = 0.06
"""Distance of the palm from the grasp region at reset, metres."""


class ManipulationScene:
    """An articulated object and a hand, compiled, with index tables for fast reads.

    Args:
        obj: the articulated object (``haoi_envs.objects.ArticulatedObject``).
        embodiment: the hand.
    """

    def __init__(self, obj, embodiment: Embodiment):
        self.obj = obj
        self.embodiment = embodiment
        self.model, self.names = embodiment.build(obj.to_element(OBJECT_PREFIX))
        m = self.model
        n: HandNames = self.names
        J = mujoco.mjtObj.mjOBJ_JOINT
        wrist = _ids(m, J, n.wrist_joint_names)
        fingers = _ids(m, J, n.finger_joint_names)
        hand_joints = np.concatenate([wrist, fingers])
        self.wrist_qpos_adr = m.jnt_qposadr[wrist].copy()  # (6,)
        self.hand_qpos_adr = m.jnt_qposadr[hand_joints].copy()  # (nh,)
        self.hand_dof_adr = m.jnt_dofadr[hand_joints].copy()  # (nh,)
        obj_joints = _ids(m, J, [OBJECT_PREFIX + j.name for j in obj.joints])
        self.obj_qpos_adr = m.jnt_qposadr[obj_joints].copy()  # (J,)
        self.obj_dof_adr = m.jnt_dofadr[obj_joints].copy()  # (J,)
        self.actuator_ids = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n.actuator_names)
        self.ctrl_range = m.actuator_ctrlrange[self.actuator_ids].copy()  # (nu, 2)
        self.kp_site_ids = _ids(m, mujoco.mjtObj.mjOBJ_SITE, n.keypoint_site_names)  # (21,)
        self.tip_site_ids = self.kp_site_ids[[4, 8, 12, 16, 20]]
        self.palm_site_id = int(_ids(m, mujoco.mjtObj.mjOBJ_SITE, [n.palm_site])[0])
        self.region_site_ids = _ids(
            m,
            mujoco.mjtObj.mjOBJ_SITE,
            [f"{OBJECT_PREFIX}grasp_{r.name}" for r in obj.grasp_regions],
        )
        self.part_body_ids = _ids(
            m, mujoco.mjtObj.mjOBJ_BODY, [OBJECT_PREFIX + p.name for p in obj.parts]
        )
        self.root_body_id = int(m.jnt_bodyid[wrist[-1]])
        # Rotation from the palm site frame to the palm frame used here (z out of the palm).
        self.palm_flip = np.eye(3) if n.palm_z_out else np.diag([1.0, -1.0, -1.0])
        # Geom tables: which geoms belong to the hand, and to which object part.
        hand_bodies = set()
        for b in range(m.nbody):
            # The hand's bodies are the root and its descendants.
            a = b
            while a > 0:
                if a == self.root_body_id:
                    hand_bodies.add(b)
                    break
                a = int(m.body_parentid[a])
        self.hand_geom = np.isin(m.geom_bodyid, sorted(hand_bodies))  # (ngeom,) bool
        self.geom_part = np.full(m.ngeom, -1, dtype=np.intp)  # (ngeom,) object part or -1
        for k, b in enumerate(self.part_body_ids):
            self.geom_part[m.geom_bodyid == b] = k
        self._palm_in_root = self._palm_offset()

    @property
    def num_hand_joints(self) -> int:
        """Number of hand joints (6 wrist + fingers)."""
        return len(self.hand_qpos_adr)

    def _palm_offset(self) -> tuple[np.ndarray, np.ndarray]:
        """Palm site pose in the hand root frame at zero wrist and finger rest pose."""
        d = mujoco.MjData(self.model)
        d.qpos[self.wrist_qpos_adr] = 0.0
        mujoco.mj_kinematics(self.model, d)
        p = d.site_xpos[self.palm_site_id].copy()
        R = d.site_xmat[self.palm_site_id].reshape(3, 3) @ self.palm_flip
        return p, R

    def wrist_qpos_for_palm(self, palm_pos: np.ndarray, palm_rot: np.ndarray) -> np.ndarray:
        """Wrist joint values that put the palm site at a pose.

        Args:
            palm_pos: (3,) desired palm site position, metres.
            palm_rot: (3, 3) desired palm orientation (z out of the palm).

        Returns:
            (6,) wrist joint values: slides (m) then Euler-xyz hinges (rad).
        """
        p0, R0 = self._palm_in_root
        R_root = palm_rot @ R0.T
        p_root = palm_pos - R_root @ p0
        euler = Rotation.from_matrix(R_root).as_euler("XYZ")
        return np.concatenate([p_root, euler])

    def approach_wrist(self, d: mujoco.MjData, region: int, rng: np.random.Generator) -> np.ndarray:
        """(6,) wrist joint values that place the palm :data:`APPROACH_STANDOFF` out from the
        grasp region ``region`` (at ``d``'s joint state), facing it, with a little jitter and a
        roll of 11-23 degrees either way about the finger axis (diversity, and it keeps the Euler
        wrist hinges away from gimbal lock when the palm faces a vertical surface, a door).
        Unclipped; draws from ``rng``."""
        mujoco.mj_kinematics(self.model, d)
        sid = self.region_site_ids[region]
        centre = d.site_xpos[sid].copy()
        approach = d.site_xmat[sid].reshape(3, 3)[:, 2].copy()
        jitter = rng.normal(0.0, 0.01, 3)
        z = approach  # palm normal points out of the palm, toward the region: -approach
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-3:
            x = np.cross(z, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        palm_z = -z
        palm_y = np.cross(palm_z, x)
        R = np.stack([x, palm_y, palm_z], axis=1)
        tilt = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.4)
        c, s = np.cos(tilt), np.sin(tilt)
        R = R @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        return self.wrist_qpos_for_palm(centre + approach * APPROACH_STANDOFF + jitter, R)

    def palm_rotation(self, d: mujoco.MjData) -> np.ndarray:
        """(3, 3) palm orientation in the object frame, z out of the palm."""
        return d.site_xmat[self.palm_site_id].reshape(3, 3) @ self.palm_flip

    def object_q(self, d: mujoco.MjData) -> np.ndarray:
        """(J,) object joint values (rad or m)."""
        return d.qpos[self.obj_qpos_adr]

    def keypoints(self, d: mujoco.MjData) -> np.ndarray:
        """(21, 3) hand keypoints in the object frame, metres."""
        return d.site_xpos[self.kp_site_ids]

    def contacts(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Hand-object contacts.

        Returns:
            ``(part, hand_geom)``: for each active hand-object contact, the object part index and
            the hand geom id, each (C,) int.
        """
        nc = d.ncon
        if nc == 0:
            e = np.zeros(0, dtype=np.intp)
            return e, e
        g = d.contact.geom[:nc]  # (C, 2)
        g1, g2 = g[:, 0], g[:, 1]
        p1, p2 = self.geom_part[g1], self.geom_part[g2]
        h1, h2 = self.hand_geom[g1], self.hand_geom[g2]
        a = h1 & (p2 >= 0)
        b = h2 & (p1 >= 0)
        return np.concatenate([p2[a], p1[b]]), np.concatenate([g1[a], g2[b]])

    def set_object_q(self, d: mujoco.MjData, q: np.ndarray) -> None:
        """Sets the object joints (rad or m) and zeroes their velocity."""
        d.qpos[self.obj_qpos_adr] = q
        d.qvel[self.obj_dof_adr] = 0.0
