"""The retargeting's two quadratic regularisers held in one ``mink.PostureTask``.

A small pull of the Shadow's finger joints toward the neutral (flat) hand, and a pull of every
hand dof toward the previous frame's solution (temporal smoothing). With costs ``p`` and ``s``
per dof, ``p^2 |q - q_n|^2 + s^2 |q - q_prev|^2`` equals, up to a constant,
``(p^2 + s^2) |q - q*|^2`` with ``q* = (p^2 q_n + s^2 q_prev) / (p^2 + s^2)``: one task whose
cost and target change from frame to frame.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class Regularisation:
    """Posture and smoothing of the hand's dofs as one task.

    Args:
        model: the model holding the hand.
        qadr: (30,) qpos addresses of the hand's joints (the 6 wrist dofs first).
        dofadr: (30,) their dof addresses.
        q_neutral: (nq,) the neutral configuration.
        posture_weight: posture cost of each finger joint, 1/rad.
        smoothing_weight: smoothing cost of the rotational dofs, 1/rad.
        smoothing_weight_translation: smoothing cost of the 3 wrist slides, 1/m.

    Attributes:
        task: the ``mink.PostureTask`` the solver stacks.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        qadr: np.ndarray,
        dofadr: np.ndarray,
        q_neutral: np.ndarray,
        posture_weight: float,
        smoothing_weight: float,
        smoothing_weight_translation: float,
    ):
        self._qadr, self._dofadr, self._q_neutral = qadr, dofadr, q_neutral
        self._posture_cost = np.zeros(model.nv)  # (nv,), 1/rad
        self._posture_cost[dofadr[6:]] = posture_weight
        smooth = np.zeros(model.nv)  # (nv,), 1/m for the slides, 1/rad otherwise
        smooth[dofadr[:3]] = smoothing_weight_translation
        smooth[dofadr[3:]] = smoothing_weight
        p2, s2 = self._posture_cost**2, smooth**2
        self._blend_cost = np.sqrt(p2 + s2)
        with np.errstate(invalid="ignore", divide="ignore"):
            self._blend_posture = np.where(p2 + s2 > 0, p2 / (p2 + s2), 0.0)
        self.task = mink.PostureTask(model, cost=self._posture_cost)
        self.task.set_target(q_neutral)

    def set(self, q_prev: np.ndarray | None) -> None:
        """Posture only (``q_prev`` None: a cold start) or posture and smoothing toward the
        previous frame's configuration ``q_prev`` (nq,)."""
        if q_prev is None:
            self.task.set_cost(self._posture_cost)
            self.task.set_target(self._q_neutral)
            return
        target = q_prev.copy()
        adr = self._qadr
        w = self._blend_posture[self._dofadr]
        target[adr] = w * self._q_neutral[adr] + (1.0 - w) * q_prev[adr]
        self.task.set_cost(self._blend_cost)
        self.task.set_target(target)
