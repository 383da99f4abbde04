"""Tracking a hand configuration with an environment's actions.

A planner, a generative model or a retargeter gives hand joint positions; the environment's
actions follow them through its position actuators: :meth:`HandTrackingMixin.actuator_targets`
turns a configuration into the actuator targets that hold it, and
:meth:`HandTrackingMixin.tracking_action` turns targets into the action that moves toward them
(the inverse of :class:`~haoi_envs.envs.action_map.ActionMap`), so
``env.step(env.tracking_action(env.actuator_targets(q)))`` tracks ``q``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from haoi_envs.errors import InvalidArgumentError

if TYPE_CHECKING:
    from haoi_envs.envs.action_map import ActionMap
    from haoi_envs.envs.manipulation_scene import ManipulationScene


class HandTrackingMixin:
    """The hand-tracking methods of :class:`~haoi_envs.envs.manipulation_env.ManipulationEnv`.

    Reads the environment's ``scene``, ``model``, ``data`` and ``actions``, and writes the
    controls it holds in ``_ctrl`` (``(nu,)``, the model's actuator order; ``_act_wrist`` and
    ``_act_finger`` index the hand's wrist and finger actuators in it); keeps a scratch ``MjData``
    of the model in ``_scratch`` (``None`` until the first call, reset with the model).
    """

    if TYPE_CHECKING:
        scene: ManipulationScene
        model: mujoco.MjModel
        actions: ActionMap
        _scratch: mujoco.MjData | None
        _ctrl: np.ndarray
        _act_wrist: np.ndarray
        _act_finger: np.ndarray

        @property
        def data(self) -> mujoco.MjData: ...

    def _hold_hand(self) -> None:
        """Sets the controls (``_ctrl`` and ``data.ctrl``) to hold the hand where it is.

        The wrist target becomes the wrist's joint values (clipped to its control range), and each
        finger actuator's target its current length (a joint's value or a tendon's length,
        clipped to its range); the other actuators get 0. Needs ``data``'s positions computed
        (``mj_forward``).
        """
        m, d, s = self.model, self.data, self.scene
        self.actions.wrist_target[:] = self.actions.clip_wrist(d.qpos[s.wrist_qpos_adr])
        self._ctrl[:] = 0.0
        self._ctrl[self._act_wrist] = self.actions.wrist_target
        # Finger targets start where the fingers are (actuator length = joint or tendon value).
        lengths = d.actuator_length[self._act_finger] / m.actuator_gear[self._act_finger, 0]
        self._ctrl[self._act_finger] = np.clip(lengths, *s.ctrl_range[6:].T)
        d.ctrl[:] = self._ctrl

    def actuator_targets(self, hand_qpos: np.ndarray) -> np.ndarray:
        """Actuator targets (nu,) that hold the hand at joint positions ``hand_qpos`` (nh,).

        Each position actuator's target is its transmission's length at that configuration (a
        joint's value, or a tendon's length), so a tracking controller can follow any planned
        hand configuration (a planned, generated or retargeted frame).

        Raises:
            InvalidArgumentError: ``hand_qpos`` is not (nh,) finite values.
        """
        q = np.asarray(hand_qpos, dtype=np.float64)
        nh = self.scene.num_hand_joints
        if q.shape != (nh,) or not np.isfinite(q).all():
            raise InvalidArgumentError(f"hand_qpos must be ({nh},) finite values, got {q.shape}")
        m = self.model
        scratch = self._scratch
        if scratch is None:
            scratch = self._scratch = mujoco.MjData(m)
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[self.scene.hand_qpos_adr] = q
        mujoco.mj_fwdPosition(m, scratch)
        ids = self.scene.actuator_ids
        lo, hi = self.scene.ctrl_range.T
        return np.clip(scratch.actuator_length[ids] / m.actuator_gear[ids, 0], lo, hi)

    @property
    def wrist_target(self) -> np.ndarray:
        """(6,) the wrist actuators' current targets (slides m, Euler hinges rad); a copy."""
        return self.actions.wrist_target.copy()

    @property
    def wrist_step(self) -> np.ndarray:
        """(6,) the most the wrist targets move in one step at full action (m, rad)."""
        return self.actions.wrist_step.copy()

    def wrist_lag(self, targets: np.ndarray) -> float:
        """How many steps' travel (at full action) the wrist target is from ``targets[:6]``
        (:meth:`ActionMap.wrist_lag`)."""
        return self.actions.wrist_lag(targets)

    def tracking_action(self, targets: np.ndarray) -> np.ndarray:
        """The action (in [-1, 1]) that moves the actuator targets toward ``targets`` (nu,).

        The wrist moves toward its target by at most one step's limit (0.01 m, 0.05 rad); the
        finger targets are set directly. The inverse of the action mapping in the class
        docstring: ``step(tracking_action(actuator_targets(q)))`` tracks a hand configuration.
        """
        t = np.asarray(targets, dtype=np.float64)
        if t.shape != (len(self.scene.actuator_ids),):
            raise InvalidArgumentError(
                f"targets must have shape ({len(self.scene.actuator_ids)},), got {t.shape}"
            )
        return self.actions.tracking_action(t)
