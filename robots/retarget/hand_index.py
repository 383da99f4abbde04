"""Where the ShadowHand's joints, keypoint sites and actuators sit in a MuJoCo model, and the
kinematic maps the retargeting reads through them (keypoints of joint positions, actuator
targets of joint positions)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from haoi_envs.errors import InvalidChoiceError
from haoi_envs.model_names import name_ids
from robots.retarget.errors import RetargetInputError
from robots.shadow.names import ShadowNames


def model_ids(
    model: mujoco.MjModel, obj: mujoco.mjtObj, names: tuple[str, ...], what: str
) -> np.ndarray:
    """(N,) ids of the named elements of one type.

    Raises:
        RetargetInputError: a name the model lacks (``what`` says which kind of element).
    """
    try:
        return name_ids(model, obj, names)
    except InvalidChoiceError as e:
        raise RetargetInputError(
            f"the model has no {what} {e.value!r}: is it a ShadowHand model built with this prefix?"
        ) from e


@dataclass(frozen=True)
class HandIndex:
    """The hand's addresses in one model.

    Attributes:
        model: the model.
        joint_ids: (30,) joint ids, ``ShadowNames.joint_names`` order (the 6 wrist dofs first).
        qadr: (30,) their qpos addresses.
        dofadr: (30,) their dof addresses.
        q_lo: (30,) lower joint limits (``-inf`` where unlimited), m / rad.
        q_hi: (30,) upper joint limits (``inf`` where unlimited).
        neutral: (30,) the flat hand at the origin's joint values (0, clipped into the limits).
        site_ids: (21,) keypoint site ids, MANO-21 order.
        palm_id: the palm site's id.
        act_qadr: (26,) qpos address of each actuator's joint.
        ctrl_lo: (26,) lower control limits (``-inf`` where unlimited).
        ctrl_hi: (26,) upper control limits.
        tendon_ids: the J1/J0 coupling tendons' ids.
    """

    model: mujoco.MjModel
    joint_ids: np.ndarray
    qadr: np.ndarray
    dofadr: np.ndarray
    q_lo: np.ndarray
    q_hi: np.ndarray
    neutral: np.ndarray
    site_ids: np.ndarray
    palm_id: int
    act_qadr: np.ndarray
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray
    tendon_ids: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel, names: ShadowNames) -> HandIndex:
        """Looks the hand's elements up by their names.

        Raises:
            RetargetInputError: the model lacks one of them.
        """
        m, n, o = model, names, mujoco.mjtObj
        joint_ids = model_ids(m, o.mjOBJ_JOINT, n.joint_names, "joint")
        act_ids = model_ids(m, o.mjOBJ_ACTUATOR, n.actuator_names, "actuator")
        lo, hi = m.jnt_range[joint_ids, 0], m.jnt_range[joint_ids, 1]
        limited = m.jnt_limited[joint_ids].astype(bool)
        ctrl = m.actuator_ctrlrange[act_ids]
        ctrl_limited = m.actuator_ctrllimited[act_ids].astype(bool)
        return cls(
            model=m,
            joint_ids=joint_ids,
            qadr=m.jnt_qposadr[joint_ids],
            dofadr=m.jnt_dofadr[joint_ids],
            q_lo=np.where(limited, lo, -np.inf),
            q_hi=np.where(limited, hi, np.inf),
            neutral=np.where(limited, np.clip(0.0, lo, hi), 0.0),
            site_ids=model_ids(m, o.mjOBJ_SITE, n.keypoint_site_names, "site"),
            palm_id=int(model_ids(m, o.mjOBJ_SITE, (n.palm_site,), "site")[0]),
            act_qadr=m.jnt_qposadr[m.actuator_trnid[act_ids, 0]],
            ctrl_lo=np.where(ctrl_limited, ctrl[:, 0], -np.inf),
            ctrl_hi=np.where(ctrl_limited, ctrl[:, 1], np.inf),
            tendon_ids=model_ids(m, o.mjOBJ_TENDON, n.coupling_tendon_names, "tendon"),
        )

    def keypoints_of(self, qpos: np.ndarray) -> np.ndarray:
        """Forward kinematics: the keypoint sites for hand joint positions.

        Args:
            qpos: (..., 30) hand joint positions (``names.joint_names`` order); the model's other
                coordinates stay at ``qpos0``.

        Returns:
            (..., 21, 3) keypoint sites in the world frame, metres.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        flat = qpos.reshape(-1, len(self.qadr))
        data = mujoco.MjData(self.model)
        out = np.zeros((len(flat), 21, 3))
        for i, q in enumerate(flat):
            data.qpos[self.qadr] = q
            mujoco.mj_kinematics(self.model, data)
            out[i] = data.site_xpos[self.site_ids]
        return out.reshape(*qpos.shape[:-1], 21, 3)

    def ctrl_from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """Position-actuator targets for hand joint positions.

        Args:
            qpos: (..., 30) hand joint positions (``names.joint_names`` order).

        Returns:
            (..., 26) targets in ``names.actuator_names`` order, clipped to the control ranges.
        """
        full = np.zeros((*np.shape(qpos)[:-1], self.model.nq))
        full[..., self.qadr] = qpos
        return np.clip(full[..., self.act_qadr], self.ctrl_lo, self.ctrl_hi)
