"""Reads of a manipulation scene's state: the ``state`` observation and the reward's measurement.

A :class:`SceneReader` is built once per scene and task: it precomputes every index, and
:meth:`SceneReader.bind` takes numpy views of an ``MjData`` once, so that a step reads the state
with a few copies and operations into one preallocated observation buffer (no fancy indexing
into new arrays, no reshapes, no concatenation). On these sizes a numpy call costs far more than
its arithmetic, so the reads use as few calls as they can.

The values are those of the direct numpy expressions, bit for bit: the same operations on the
same operands (``np.dot`` runs the same BLAS routine as ``@``), only written into buffers.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.manipulation_task import ManipulationTask, Measurement

PYTHON_CONTACT_SCAN = 32
"""Up to this many contacts, :meth:`SceneReader.num_contacts` scans them in Python (cheaper than
numpy's calls on a few elements); above it, with numpy."""


def _as_slice(idx: np.ndarray) -> slice | None:
    """``idx`` as a slice when it is a run of consecutive indices, else ``None``."""
    idx = np.asarray(idx, dtype=np.intp).ravel()
    if len(idx) and (np.diff(idx) == 1).all():
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return None


class SceneReader:
    """The observation and the reward's measurement of a scene, read from bound ``MjData``.

    Call :meth:`bind` with the simulation's data (again whenever it is replaced) and
    :meth:`set_region` with the episode's target grasp region before reading.

    Args:
        scene: the compiled scene.
        task: the task (its goal is part of the observation, its joint is measured).
        moved_part: index of the object part the task moves (contacts with it are counted).
    """

    def __init__(self, scene: ManipulationScene, task: ManipulationTask, moved_part: int):
        self.scene, self.task = scene, task
        self.layout = task.observation_layout(scene.num_hand_joints)
        self._obs = np.zeros(self.layout.size)  # (D,) filled in place, returned as a copy
        self._entry = {name: self._obs[sl] for name, sl in self.layout.slices.items()}
        self._goal = np.array(task.goal, dtype=np.float64)  # (J,) constant over the episode
        self._entry["goal"][...] = self._goal
        self._kp_flat = (scene.kp_site_ids[:, None] * 3 + np.arange(3)).ravel()  # (63,)
        self._centroid_sites = np.append(scene.tip_site_ids, scene.palm_site_id)  # (6,)
        hand, part = scene.hand_geom, scene.geom_part == moved_part
        assert not (hand & part).any(), "a geom of the hand belongs to the object"
        # Per geom 1 (hand), 3 (moved part) or 0: a contact's pair sums to 4 exactly when it is
        # between the hand and the moved part, in either order (ManipulationScene.contacts).
        self._geom_code = hand.astype(np.intp) + 3 * part.astype(np.intp)  # (ngeom,)
        self._geom_code_list = self._geom_code.tolist()
        self._flip = np.asarray(scene.palm_flip, dtype=np.float64)
        self._Rp = np.empty((3, 3))  # palm orientation, z out of the palm
        self._RpT = self._Rp.T
        self._rel = np.empty((3, 3))  # region orientation in the palm frame
        self._rel_flat = self._rel.reshape(9)
        self._vec = np.empty(3)
        self._rows = np.empty((len(self._centroid_sites), 3))
        self._diff = np.empty(3)
        self._joint_adr = int(scene.obj_qpos_adr[task.joint])
        self._region = 0
        self._data: mujoco.MjData | None = None

    @property
    def size(self) -> int:
        """Length D of the ``state`` observation."""
        return self.layout.size

    def bind(self, data: mujoco.MjData) -> None:
        """Reads from ``data`` from now on (its arrays' views are taken once, here)."""
        s, e = self.scene, self._entry
        self._data = data
        self._qpos, self._site_xpos = data.qpos, data.site_xpos
        # Each entry read from data: (entry, source view) to copy, or (entry, source, indices)
        # to gather where the indices are not a run.
        sources = (
            ("hand qpos", data.qpos, s.hand_qpos_adr),
            ("hand qvel", data.qvel, s.hand_dof_adr),
            ("wrist position", data.xpos[s.root_body_id], None),
            ("wrist quaternion", data.xquat[s.root_body_id], None),
            ("keypoints", data.site_xpos.reshape(-1), self._kp_flat),
            ("object q", data.qpos, s.obj_qpos_adr),
            ("object qdot", data.qvel, s.obj_dof_adr),
        )
        self._copies: list[tuple[np.ndarray, np.ndarray]] = []
        self._gathers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for name, src, idx in sources:
            sel = slice(None) if idx is None else _as_slice(idx)
            if sel is not None:
                assert src[sel].shape == e[name].shape, name
                self._copies.append((e[name], src[sel]))
            else:
                self._gathers.append((e[name], src, np.asarray(idx, dtype=np.intp)))
        self._palm_pos = data.site_xpos[s.palm_site_id]
        self._palm_mat = data.site_xmat[s.palm_site_id].reshape(3, 3)
        self.set_region(self._region)

    def set_region(self, region: int) -> None:
        """The target grasp region (an index into the object's regions) of the episode."""
        self._region = int(region)
        if self._data is None:
            return
        sid = int(self.scene.region_site_ids[self._region])
        self._region_pos = self._data.site_xpos[sid]
        self._region_mat = self._data.site_xmat[sid].reshape(3, 3)

    def observe(self) -> np.ndarray:
        """(D,) float64 the ``state`` observation (a new array; non-finite entries become 0)."""
        for dst, src in self._copies:
            dst[...] = src
        for dst, src, idx in self._gathers:
            src.take(idx, out=dst)
        e = self._entry
        # Positional outputs: on these sizes a keyword costs as much as the operation.
        np.subtract(self._goal, e["object q"], e["goal - q"])
        Rp, rel = self._Rp, self._rel
        np.dot(self._palm_mat, self._flip, Rp)
        np.dot(self._RpT, self._region_mat, rel)
        mujoco.mju_mat2Quat(e["region quaternion"], self._rel_flat)
        vec = self._vec
        np.subtract(self._region_pos, self._palm_pos, vec)
        np.dot(vec, Rp, e["region position"])
        o = self._obs
        if not math.isfinite(np.add.reduce(o)):  # o.sum(), without its Python wrapper
            np.nan_to_num(o, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
            e["goal"][...] = self._goal
        return o.copy()

    def num_contacts(self) -> int:
        """Contacts between the hand and the moved part."""
        d = self._data
        assert d is not None, "bind() the reader to data first"
        ncon = d.ncon
        if not ncon:
            return 0
        geom = d.contact.geom  # (ncon, 2)
        if ncon <= PYTHON_CONTACT_SCAN:
            code, n = self._geom_code_list, 0
            for g1, g2 in geom.tolist():
                if code[g1] + code[g2] == 4:
                    n += 1
            return n
        pair_sum = np.add.reduce(self._geom_code.take(geom), 1)  # (ncon,)
        return int(np.count_nonzero(pair_sum == 4))

    def reach_distance(self) -> float:
        """Distance from the palm-and-fingertip centroid to the region's centre, m."""
        # rows.mean(0) - region in Python floats: numpy's mean adds the rows in order, from the
        # first, then divides by their count, as here (bit for bit); the squared norm stays
        # numpy's (its BLAS dot may fuse multiply-adds, which Python's arithmetic does not).
        rows = self._site_xpos.take(self._centroid_sites, 0, self._rows).tolist()
        cx, cy, cz = rows[0]
        for x, y, z in rows[1:]:
            cx += x
            cy += y
            cz += z
        n = float(len(rows))
        rx, ry, rz = self._region_pos.tolist()
        diff = self._diff
        diff[0], diff[1], diff[2] = cx / n - rx, cy / n - ry, cz / n - rz
        return math.sqrt(float(diff.dot(diff)))

    def measure(self) -> Measurement:
        """What the task's reward reads (:meth:`ManipulationTask.get_reward`)."""
        return Measurement(
            float(self._qpos[self._joint_adr]), self.num_contacts(), self.reach_distance()
        )
