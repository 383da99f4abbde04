"""The per-frame solver of the retargeting: the ShadowHand fitted to one frame of keypoints.

Per frame, a few differential-IK steps (``mink.solve_ik``, QP solver daqp) move the ShadowHand
configuration (6-DoF wrist base included) so that its 21 keypoint sites follow the scaled human
keypoints. The QP (its terms built by :class:`~robots.retarget.ik_problem.IKProblem`) stacks:

- :class:`~robots.retarget.keypoint_task.KeypointTask`: the 21 site positions (position only),
  with a cost per keypoint group, Levenberg-Marquardt damping (``lm_damping``) and Huber weights
  (``robust_delta``) that bound the steps toward unreachable targets (or, with
  ``keypoint_task="frame_tasks"``, 21 position-only ``mink.FrameTask``: same optimum, slower);
- a ``mink.FrameTask`` on the palm site, orientation only, whose target is the wrist frame built
  from keypoints 0, 5, 9 and 13 (:func:`~robots.retarget.wrist_frame.wrist_frame`), corrected by
  the fixed offset between the same construction on the Shadow's own keypoints and its palm;
- a ``mink.PostureTask`` that holds two quadratic regularisers in one task
  (:class:`~robots.retarget.regularisation.Regularisation`): a small pull of the 24 Shadow
  joints toward the neutral (flat) hand, and a pull of every hand dof toward the previous
  frame's solution (temporal smoothing);
- limits: ``mink.ConfigurationLimit`` (joint ranges),
  :class:`~robots.retarget.tendon_limit.TendonLimit` (the J1/J0 coupling tendons) and, when the
  model holds other collision geoms (an object), ``mink.CollisionAvoidanceLimit``; the other
  bodies' dofs are frozen with ``mink.DofFreezingTask`` constraints.

Each frame starts from the previous frame's solution (warm start) and stops after ``max_iters``
steps or as soon as a step moved no keypoint site by more than ``step_tol`` (adaptive stop). The
first valid frame starts from an analytic wrist alignment (base pose from the keypoint wrist
frame, flat fingers) and gets up to ``init_iters`` steps. The steps are
:class:`~robots.retarget.solve_loop.SolveLoop`'s; :class:`FrameSolver` sets each frame's targets
and regularisation, picks the start and holds the previous solution on a failed frame.

Modes (``RetargetConfig.mode``): ``"keypoints"`` (the default) is the above; ``"object"`` adds,
when the solver's model holds an object (``obj``), the terms of
:mod:`robots.retarget.object_terms` that act within a frame: MuJoCo-detected collision and
finger-against-finger limits, a converged and penetration-free first frame (free convergence,
then the collision limit, then a push-out), and the contact targets the sequence retargeter
(:class:`~robots.retarget.retargeter.Retargeter`) sets per frame. Without an object it is the
plain mode. Targets are the scaled keypoints in the world (object) frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

from robots.retarget.config import RetargetConfig
from robots.retarget.errors import RetargetInputError
from robots.retarget.hand_index import HandIndex
from robots.retarget.ik_problem import IKProblem
from robots.retarget.object_mode import ObjectJoints
from robots.retarget.solve_loop import PENETRATION_TOLERANCE, PUSH_OUT_STEPS, SolveLoop
from robots.retarget.wrist_frame import wrist_frame
from robots.shadow.model import DEFAULT_PREFIX, build_shadow_model, shadow_names
from robots.shadow.names import ShadowNames
from robots.shadow.wrist_pose import euler_xyz

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

__all__ = ["PENETRATION_TOLERANCE", "PUSH_OUT_STEPS", "FrameSolution", "FrameSolver"]


@dataclass(frozen=True)
class FrameSolution:
    """One solved frame.

    Attributes:
        qpos: (30,) hand joint positions (``ShadowNames.joint_names`` order), m / rad.
        robot_keypoints: (21, 3) keypoint sites, world frame, metres.
        error: (21,) distance to the targets, metres (NaN if the frame was invalid).
        iterations: solver iterations spent.
        held: the frame repeats the previous solution.
        invalid: the input had missing/non-finite/degenerate keypoints.
    """

    qpos: np.ndarray
    robot_keypoints: np.ndarray
    error: np.ndarray
    iterations: int
    held: bool
    invalid: bool


class FrameSolver:
    """The IK problem of one frame: the ShadowHand's keypoint sites fitted to scaled targets,
    warm-started from the previous frame (:meth:`solve_frame`).

    The sequence retargeter :class:`~robots.retarget.retargeter.Retargeter` builds on it (the
    scale, the object mode's per-sequence terms, whole sequences).

    Attributes:
        problem: the QP's terms (:class:`~robots.retarget.ik_problem.IKProblem`); the solver's
            ``keypoint_task``, ``frame_task_set``, ``orientation_task``, ``regularisation``,
            ``posture_task``, ``tendon_limit``, ``limits``, ``constraints``, ``object_terms``,
            ``contact_task`` and ``penetration_task`` are its objects.
        loop: the IK steps (:class:`~robots.retarget.solve_loop.SolveLoop`) on ``configuration``.
        configuration: the model's configuration the steps move (hand and posed object).
        rest_keypoints: (21, 3) the flat hand's keypoint sites from its wrapper body, metres.
        scale: the human-to-robot scale in use (``config.scale``, or set by the retargeter).
    """

    def __init__(
        self,
        config: RetargetConfig | None = None,
        model: mujoco.MjModel | None = None,
        names: ShadowNames | None = None,
        prefix: str = DEFAULT_PREFIX,
        obj: ArticulatedObject | None = None,
    ):
        """Builds the IK problem.

        Args:
            config: settings (defaults if None).
            model: a model holding the ShadowHand (e.g. from ``build_shadow_scene`` with an
                object); None builds the standalone hand.
            names: the hand's names in ``model`` (derived from ``prefix`` if None).
            prefix: the hand's name prefix, used when ``names`` is None.
            obj: the object in ``model`` (attached with :data:`~haoi_envs.mjcf.OBJECT_PREFIX`),
                needed by the ``"object"`` mode (:mod:`robots.retarget.object_terms`).
        """
        self.config = config or RetargetConfig()
        self.obj = obj
        if model is None:
            model, names = build_shadow_model(prefix)
        self.names = names or shadow_names(prefix)
        self.model = model
        cfg = self.config
        m = model
        n = self.names

        self.index = idx = HandIndex.of(m, n)
        self._qadr, self._dofadr, self._site_ids = idx.qadr, idx.dofadr, idx.site_ids
        self._palm_id, self._q_lo, self._q_hi = idx.palm_id, idx.q_lo, idx.q_hi
        self.configuration = mink.Configuration(m)
        self._q_neutral = m.qpos0.copy()
        self._q_neutral[self._qadr] = idx.neutral

        # The QP's terms (the problem's own objects, under the solver's names).
        self.problem = p = IKProblem.build(m, n, idx, self._q_neutral, cfg, obj)
        self.keypoint_task, self.frame_task_set = p.keypoint_task, p.frame_task_set
        self._keypoint_tasks, self.orientation_task = p.keypoint_tasks, p.orientation_task
        self.regularisation, self.posture_task = p.regularisation, p.regularisation.task
        self.tendon_limit, self.limits, self.constraints = p.tendon_limit, p.limits, p.constraints
        self.object_terms, self.contact_task = p.object_terms, p.contact_task
        self.penetration_task = p.penetration_task
        joints = ObjectJoints.of(m, obj)
        self._obj_qadr, self._obj_lo, self._obj_hi = joints.qadr, joints.lo, joints.hi
        self.loop = SolveLoop(p, self.configuration, cfg, self._site_ids)

        # The Shadow at rest: keypoints and the palm orientation in the wrapper (= world) frame.
        self.configuration.update(self._q_neutral_at_origin())
        self.rest_keypoints = self.keypoint_task.positions(self.configuration).copy()
        self.rest_keypoints -= self.configuration.data.xpos[
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n.wrapper_body)
        ]
        palm_rest = self.configuration.data.site_xmat[self._palm_id].reshape(3, 3).copy()
        # target palm = wrist_frame(targets) @ offset
        self._palm_offset = wrist_frame(self.rest_keypoints).T @ palm_rest
        self._wrapper_from_palm = palm_rest.T

        self._wxyz_xyz = np.zeros(7)
        self.scale: float | None = cfg.scale
        self.reset()

    # ------------------------------------------------------------------ set-up helpers

    def _q_neutral_at_origin(self) -> np.ndarray:
        q = self._q_neutral.copy()
        q[self._qadr[:6]] = 0.0
        return q

    def set_object_q(self, q: np.ndarray) -> None:
        """Poses the model's object joints (rad or m, clipped to their ranges: the joint limits
        bind every dof, and a frozen one outside its range makes the QP infeasible) for the next
        frames' collision limits."""
        data = self.configuration.data
        data.qpos[self._obj_qadr] = np.clip(q, self._obj_lo, self._obj_hi)
        self.configuration.update()

    @property
    def hand_qpos(self) -> np.ndarray:
        """(30,) current hand joint positions (``names.joint_names`` order)."""
        return self.configuration.data.qpos[self._qadr].copy()

    def keypoints_of(self, qpos: np.ndarray) -> np.ndarray:
        """(..., 21, 3) keypoint sites (m) of hand joint positions (..., 30)
        (:meth:`HandIndex.keypoints_of`)."""
        return self.index.keypoints_of(qpos)

    def ctrl_from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """(..., 26) actuator targets of hand joint positions (..., 30)
        (:meth:`HandIndex.ctrl_from_qpos`)."""
        return self.index.ctrl_from_qpos(qpos)

    # ------------------------------------------------------------------ per-frame solving

    def reset(self) -> None:
        """Forgets the previous frame (the next frame is a cold start)."""
        self._has_solution = False
        self._penetrating = False
        self._q_prev2: np.ndarray | None = None
        self.configuration.update(self._q_neutral_at_origin())

    def aligned_configuration(self, targets: np.ndarray) -> np.ndarray:
        """The analytic cold start: wrist base posed from the keypoint wrist frame, flat fingers.

        Args:
            targets: (21, 3) world-frame targets (already scaled), metres.

        Returns:
            (nq,) full model configuration.
        """
        wrapper = wrist_frame(targets) @ self._palm_offset @ self._wrapper_from_palm
        q = self._q_neutral.copy()
        q[self._obj_qadr] = self.configuration.data.qpos[self._obj_qadr]  # the posed object
        q[self._qadr[3:6]] = euler_xyz(wrapper)
        q[self._qadr[:3]] = targets[0] - wrapper @ self.rest_keypoints[0]
        return q

    @property
    def _penetrating(self) -> bool:
        """Whether the next steps include the push-out task (:attr:`SolveLoop.penetrating`)."""
        return self.loop.penetrating

    @_penetrating.setter
    def _penetrating(self, value: bool) -> None:
        self.loop.penetrating = value

    def _check_penetration(self) -> bool:
        """:meth:`SolveLoop.check_penetration`: whether a hand geom is too deep in the scene."""
        return self.loop.check_penetration()

    def _set_targets(self, targets: np.ndarray, frame: np.ndarray | None = None) -> bool:
        """Sets the keypoint and palm targets; False if the wrist frame is degenerate.

        Args:
            targets: (21, 3) world targets, metres.
            frame: (3, 3) their wrist frame (:func:`wrist_frame`), computed if None.
        """
        palm = wrist_frame(targets) if frame is None else frame
        if not np.isfinite(palm).all():
            return False
        self.keypoint_task.set_target(targets)
        wxyz_xyz = self._wxyz_xyz
        mujoco.mju_mat2Quat(wxyz_xyz[:4], (palm @ self._palm_offset).ravel())
        wxyz_xyz[4:] = targets[0]
        self.orientation_task.set_target(mink.SE3(wxyz_xyz=wxyz_xyz))
        return True

    def solve_frame(self, targets: np.ndarray, frame: np.ndarray | None = None) -> FrameSolution:
        """Solves one frame of already scaled world-frame targets, warm-started.

        Args:
            targets: (21, 3) targets, metres; any non-finite value makes the frame invalid (the
                previous solution is held).
            frame: (3, 3) wrist frame of the targets (:func:`wrist_frame`), computed if None.

        Returns:
            The frame's solution.
        """
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != (21, 3):
            raise RetargetInputError(f"frame targets must have shape (21, 3), got {targets.shape}")
        valid = bool(np.isfinite(targets).all()) and self._set_targets(targets, frame)
        if not valid:
            return self._held(invalid=True)
        q_prev = self.configuration.data.qpos.copy()
        had_solution = self._has_solution
        if had_solution:
            self.regularisation.set(q_prev)
            if self._q_prev2 is not None and self.config.prediction > 0:
                q_pred = q_prev + self.config.prediction * (q_prev - self._q_prev2)
                q_pred[self._qadr] = np.clip(q_pred[self._qadr], self._q_lo, self._q_hi)
                self.configuration.update(q_pred)
            tol = None if self.object_terms is None else self.config.object_step_tol
            iters, ok = self.loop.iterate(self.config.max_iters, tol)
        else:
            self.regularisation.set(None)
            self.configuration.update(self.aligned_configuration(targets))
            if self.object_terms is None:
                iters, ok = self.loop.iterate(self.config.init_iters)
            else:
                iters, ok = self.loop.cold_start_object()
        q = self.configuration.data.qpos
        if not ok or not np.isfinite(q).all():
            self.configuration.update(q_prev)
            return self._held(invalid=False, iterations=iters)
        self._q_prev2 = q_prev if had_solution else None
        self._has_solution = True
        pos = self.keypoint_task.positions(self.configuration)
        return FrameSolution(
            qpos=q[self._qadr].copy(),
            robot_keypoints=pos.copy(),
            error=np.linalg.norm(pos - targets, axis=1),
            iterations=iters,
            held=False,
            invalid=False,
        )

    def _held(self, invalid: bool, iterations: int = 0) -> FrameSolution:
        self._q_prev2 = None  # no velocity prediction across a gap
        pos = self.keypoint_task.positions(self.configuration)
        return FrameSolution(
            qpos=self.configuration.data.qpos[self._qadr].copy(),
            robot_keypoints=pos.copy(),
            error=np.full(21, np.nan),
            iterations=iterations,
            held=True,
            invalid=invalid,
        )

    def cold_error(self, targets: np.ndarray, iterations: int) -> float | None:
        """Mean keypoint error (m) after a cold start of ``iterations`` steps on ``targets``
        (21, 3), or ``None`` for targets with a degenerate wrist frame. Forgets the previous
        frame (the next frame is a cold start)."""
        if not self._set_targets(targets):
            return None
        self._has_solution = False
        self.regularisation.set(None)
        self.configuration.update(self.aligned_configuration(targets))
        self.loop.iterate(iterations)
        pos = self.keypoint_task.positions(self.configuration)
        return float(np.linalg.norm(pos - targets, axis=1).mean())
