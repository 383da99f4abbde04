"""A mink limit that keeps fixed tendons within their length range (the J1/J0 coupling)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from haoi_envs.errors import InvalidArgumentError

ONE_DOF_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class TendonLimit(mink.Limit):
    """Inequality constraint ``lo <= L(q + dq) <= hi`` on limited fixed tendons.

    A fixed tendon's length is linear in its joints, ``L = sum_j c_j q_j``, so its Jacobian is
    constant and the limit is exact: ``gain (lo - L) <= J dq <= gain (hi - L)``. The ShadowHand's
    ``T_*J1c`` tendons, ``0.00705 q_J0 - 0.00805 q_J1`` in ``[-0.001, 0.001]`` m, couple each
    finger's distal joint to its middle joint (``q_J0 = 1.142 q_J1 +- 0.142`` rad) just as they
    do in the physics.
    """

    def __init__(self, model: mujoco.MjModel, tendon_ids: list[int], gain: float = 0.95):
        """Creates the limit.

        Args:
            model: the MuJoCo model.
            tendon_ids: ids of limited fixed tendons over hinge or slide joints.
            gain: fraction of the remaining range a step may use, (0, 1].

        Raises:
            InvalidArgumentError: if a tendon is not a limited fixed tendon of 1-dof joints.
        """
        self.tendon_ids = np.asarray(tendon_ids, dtype=np.int64)
        self.gain = gain
        n = len(self.tendon_ids)
        self.jacobian = np.zeros((n, model.nv))  # (n, nv), m/rad
        self._qposadr: list[np.ndarray] = []
        self._coef: list[np.ndarray] = []
        for row, t in enumerate(self.tendon_ids):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, int(t))
            adr, num = model.tendon_adr[t], model.tendon_num[t]
            if not model.tendon_limited[t]:
                raise InvalidArgumentError(f"tendon {name!r} has no length range to keep")
            for w in range(adr, adr + num):
                if int(model.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                    raise InvalidArgumentError(f"tendon {name!r} is not a fixed tendon")
                j = model.wrap_objid[w]
                if int(model.jnt_type[j]) not in ONE_DOF_JOINTS:
                    raise InvalidArgumentError(f"tendon {name!r} spans a multi-dof joint")
                self.jacobian[row, model.jnt_dofadr[j]] += model.wrap_prm[w]
        qposadr = np.zeros(model.nv, dtype=np.int64)
        for j in range(model.njnt):
            if int(model.jnt_type[j]) in ONE_DOF_JOINTS:
                qposadr[model.jnt_dofadr[j]] = model.jnt_qposadr[j]
        cols = np.flatnonzero(np.any(self.jacobian != 0, axis=0))
        self._cols, self._qcols = cols, qposadr[cols]
        self._jcols = self.jacobian[:, cols]
        self.lower = model.tendon_range[self.tendon_ids, 0].copy()
        self.upper = model.tendon_range[self.tendon_ids, 1].copy()
        self._g = np.vstack([self.jacobian, -self.jacobian])

    def lengths(self, configuration: mink.Configuration) -> np.ndarray:
        """(n,) current tendon lengths, metres."""
        return self._jcols @ configuration.data.qpos[self._qcols]

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        del dt  # the limit is on positions
        length = self.lengths(configuration)
        h = np.concatenate([self.gain * (self.upper - length), self.gain * (length - self.lower)])
        return mink.Constraint(G=self._g, h=h)
