"""One environment step of physics: ``frame_skip`` MuJoCo steps, rolled back if they diverge.

A step diverges when MuJoCo raises one of :data:`WARNINGS_DIVERGED` (bad accelerations,
positions or velocities, after which it resets the state itself) or the positions become
non-finite; the stepper then restores the positions and velocities from before the step, so the
environment can truncate the episode on the last finite state.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

WARNINGS_DIVERGED = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
"""The MuJoCo warnings that mark a diverged simulation."""
_W0, _W1, _W2 = (int(w) for w in WARNINGS_DIVERGED)


class PhysicsStepper:
    """Steps one model's simulation state by several physics steps at a time, guarding divergence.

    Args:
        model: the model.

    Attributes:
        model: the model.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self._good_qpos = np.zeros(model.nq)
        self._good_qvel = np.zeros(model.nv)
        self._warn0 = 0

    def bind(self, data: mujoco.MjData) -> None:
        """Steps ``data`` (an ``MjData`` of the model) from now on."""
        self._data = data
        self._qpos, self._qvel = data.qpos, data.qvel
        self._warning_number = data.warning.number

    def warnings(self) -> int:
        """How many times the warnings of a diverging simulation were raised (in the data)."""
        w = self._warning_number
        return int(w[_W0]) + int(w[_W1]) + int(w[_W2])

    def mark(self) -> None:
        """Takes the warnings raised so far as the baseline (after a reset): only new ones
        count as a divergence."""
        self._warn0 = self.warnings()

    def step(self, frame_skip: int) -> bool:
        """Advances the data by ``frame_skip`` physics steps, with the controls it holds.

        Runs ``mj_step2``, ``frame_skip - 1`` ``mj_step`` and ``mj_step1``: the same physics as
        ``frame_skip`` ``mj_step`` calls, with positions, contacts and sites in sync with qpos
        for the observation. On divergence the positions and velocities from before the step are
        restored (``mj_forward`` run on them) and the warnings so far become the baseline.

        Args:
            frame_skip: physics steps (``model.opt.timestep`` each), at least 1.

        Returns:
            Whether the step diverged.
        """
        m, d = self.model, self._data
        qpos, qvel = self._qpos, self._qvel
        self._good_qpos[...] = qpos
        self._good_qvel[...] = qvel
        mujoco.mj_step2(m, d)
        if frame_skip > 1:
            mujoco.mj_step(m, d, nstep=frame_skip - 1)
        mujoco.mj_step1(m, d)
        diverged = self.warnings() != self._warn0 or not math.isfinite(np.add.reduce(qpos))
        if diverged:
            qpos[:], qvel[:] = self._good_qpos, self._good_qvel
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_forward(m, d)
            self._warn0 = self.warnings()
        return diverged
