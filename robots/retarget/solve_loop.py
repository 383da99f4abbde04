"""The solve loop of the per-frame solver: differential-IK steps until the keypoints stop moving.

Each step solves the QP of :class:`~robots.retarget.ik_problem.IKProblem` (``mink.solve_ik``,
``RetargetConfig.solver``) and integrates the velocity into the configuration; the loop stops
after a given number of steps, as soon as a step moved no keypoint site by more than the step
tolerance (adaptive stop), or when a step has no (finite) solution. The ``"object"`` mode's
first frame is converged in three stages (:meth:`SolveLoop.cold_start_object`).
"""

from __future__ import annotations

import mink
import numpy as np

from robots.retarget.config import RetargetConfig
from robots.retarget.ik_problem import IKProblem

PENETRATION_TOLERANCE = 5e-4
"""``"object"`` mode: the first frame is pushed out of the scene until no hand geom is deeper
than this (m), within ``init_iters`` steps."""
PUSH_OUT_STEPS = 5
"""Steps between the penetration checks of that push-out."""
PUSH_OUT_PROGRESS = 1e-4
"""The push-out stops early once a round of :data:`PUSH_OUT_STEPS` steps took less than this
(m) off the overlaps' total depth beyond :data:`PENETRATION_TOLERANCE`: it has stalled (the
keypoint targets hold the hand where it is, e.g. two fingertips pressed together by a pinch),
and further rounds only cost time."""


class SolveLoop:
    """The IK steps of one frame, from the configuration's current state.

    Args:
        problem: the QP's terms.
        configuration: the configuration the steps move (shared with the solver).
        config: the settings (``step_tol``, ``solver``, ``damping``, ``init_iters``, the object
            mode's cold start).
        site_ids: (21,) keypoint site ids (the adaptive stop watches them).

    Attributes:
        penetrating: whether the next steps include the push-out task (set by
            :meth:`check_penetration`, cleared by the solver for a new sequence or frame).
    """

    def __init__(
        self,
        problem: IKProblem,
        configuration: mink.Configuration,
        config: RetargetConfig,
        site_ids: np.ndarray,
    ):
        self.problem = problem
        self.configuration = configuration
        self.config = config
        self.site_ids = site_ids
        self.penetrating = False

    def iterate(
        self, iters: int, step_tol: float | None = None, free: bool = False
    ) -> tuple[int, bool]:
        """Runs up to ``iters`` IK steps from the current configuration.

        The keypoint task's target must be set (with ``keypoint_task="frame_tasks"`` the 21
        frame tasks take it from there, as seen from the current configuration).

        Args:
            iters: most steps.
            step_tol: adaptive-stop threshold (m); ``config.step_tol`` if None.
            free: without the collision limit and the contact task (joint and tendon limits
                only).

        Returns:
            (steps taken, whether every step was solved).
        """
        cfg, problem = self.config, self.problem
        tol = cfg.step_tol if step_tol is None else step_tol
        tasks, limits = problem.stack(free, self.penetrating)
        if problem.frame_task_set is not None:
            target = problem.keypoint_task.target
            assert target is not None, "the solver sets the targets before the steps"
            problem.frame_task_set.set_target(target, self.configuration)
        sites = self.configuration.data.site_xpos
        before = sites[self.site_ids]
        for it in range(iters):
            try:
                v = mink.solve_ik(
                    self.configuration, tasks, 1.0, cfg.solver, damping=cfg.damping,
                    limits=limits, constraints=problem.constraints,
                )  # fmt: skip
            except mink.NoSolutionFound:
                return it, False
            if not np.isfinite(v).all():
                return it, False
            self.configuration.integrate_inplace(v, 1.0)
            after = sites[self.site_ids]
            # Adaptive stop: the step moved no keypoint site by more than step_tol.
            if np.abs(after - before).max() < tol:
                return it + 1, True
            before = after
        return iters, True

    def cold_start_object(self) -> tuple[int, bool]:
        """The ``"object"`` mode's first frame: converge free, then with the object.

        From the wrist alignment the fingers must curl round the part, which the collision
        limit forbids (the plain mode's cold start stops there, up to 40 mm off, and the next
        frames take 20-60 frames to catch up): the hand is first converged to the keypoints
        without the collision limit (``lm_damping`` ``object_init_lm_damping``, adaptive stop
        at ``object_init_step_tol``), then refined with the collision limit and the contact
        targets (up to ``init_iters`` steps), then pushed out of the part (up to ``init_iters``
        more, :data:`PUSH_OUT_STEPS` at a time, stopping once a round gains less than
        :data:`PUSH_OUT_PROGRESS`).

        Returns:
            (steps taken, whether every step was solved).
        """
        cfg = self.config
        task = self.problem.keypoint_task
        lm = task.lm_damping
        task.lm_damping = cfg.object_init_lm_damping
        try:
            free, ok = self.iterate(cfg.init_iters, cfg.object_init_step_tol, free=True)
        finally:
            task.lm_damping = lm
        if not ok:
            return free, False
        refined, ok = self.iterate(cfg.init_iters, cfg.object_init_step_tol)
        # Push out what the free convergence left inside the part (the adaptive stop sees
        # keypoints only), a few steps at a time, up to init_iters more, until no overlap is
        # deeper than the tolerance or a round no longer takes any depth off the overlaps.
        pushed = 0
        excess = self.overlap_excess() if ok else 0.0
        while ok and pushed < cfg.init_iters and excess > 0.0:
            more, ok = self.iterate(PUSH_OUT_STEPS, 0.0)
            pushed += more
            before, excess = excess, self.overlap_excess()
            if before - excess < PUSH_OUT_PROGRESS:
                break
        return free + refined + pushed, ok

    def overlap_excess(self) -> float:
        """The overlaps of hand geoms in the scene or in each other, summed over the pairs,
        beyond :data:`PENETRATION_TOLERANCE` each (m; 0: none deeper); sets :attr:`penetrating`
        as :meth:`check_penetration` does."""
        pen = self.problem.penetration_task
        if pen is None:
            self.penetrating = False
            return 0.0
        dist, _ = pen.overlaps(self.configuration)
        excess = float(np.clip(-dist - PENETRATION_TOLERANCE, 0.0, None).sum())
        self.penetrating = excess > 0.0
        return excess

    def check_penetration(self) -> bool:
        """Whether a hand geom is deeper than :data:`PENETRATION_TOLERANCE` (m) in the scene (or
        in another hand geom); sets :attr:`penetrating` (False without a push-out task)."""
        return self.overlap_excess() > 0.0
