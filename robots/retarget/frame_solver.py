"""The per-frame solver of the retargeting: the ShadowHand fitted to one frame of keypoints.

Per frame, a few differential-IK steps (``mink.solve_ik``, QP solver daqp) move the ShadowHand
configuration (6-DoF wrist base included) so that its 21 keypoint sites follow the scaled human
keypoints. The QP stacks:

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
frame, flat fingers) and gets up to ``init_iters`` steps.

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

from haoi_envs.constants import KEYPOINT_GROUPS
from robots.retarget.config import RetargetConfig
from robots.retarget.errors import RetargetInputError
from robots.retarget.frame_task_set import FrameTaskSet
from robots.retarget.hand_index import HandIndex
from robots.retarget.keypoint_task import KeypointTask
from robots.retarget.object_mode import ObjectJoints, ObjectMode
from robots.retarget.object_terms import ContactTask, ObjectTerms, PenetrationTask
from robots.retarget.regularisation import Regularisation
from robots.retarget.tendon_limit import TendonLimit
from robots.retarget.wrist_frame import euler_xyz, wrist_frame
from robots.shadow.model import DEFAULT_PREFIX, build_shadow_model, shadow_names
from robots.shadow.names import ShadowNames

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

PENETRATION_TOLERANCE = 5e-4
"""``"object"`` mode: the first frame is pushed out of the scene until no hand geom is deeper
than this (m), within ``init_iters`` steps."""
PUSH_OUT_STEPS = 5
"""Steps between the penetration checks of that push-out."""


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

        weights = np.zeros(21)
        for group, w in cfg.group_weights.items():
            weights[list(KEYPOINT_GROUPS[group])] = w
        self.keypoint_task = KeypointTask(
            m, self._site_ids, weights, lm_damping=cfg.lm_damping, robust_delta=cfg.robust_delta
        )
        self.frame_task_set: FrameTaskSet | None = None
        self._keypoint_tasks: list[mink.Task] = [self.keypoint_task]
        if cfg.keypoint_task == "frame_tasks":
            self.frame_task_set = FrameTaskSet(m, self._site_ids, weights, cfg.lm_damping)
            self._keypoint_tasks = list(self.frame_task_set.tasks)
        self.orientation_task = mink.FrameTask(
            n.palm_site, "site", position_cost=0.0, orientation_cost=cfg.orientation_weight
        )
        hand_dofs = np.zeros(m.nv, dtype=bool)
        hand_dofs[self._dofadr] = True
        self.regularisation = Regularisation(
            m, self._qadr, self._dofadr, self._q_neutral, cfg.posture_weight,
            cfg.smoothing_weight, cfg.smoothing_weight_translation,
        )  # fmt: skip
        self.posture_task = self.regularisation.task

        self.tendon_limit = TendonLimit(m, list(idx.tendon_ids), gain=cfg.limit_gain)
        self.limits: list[mink.Limit] = [
            mink.ConfigurationLimit(m, gain=cfg.limit_gain),
            self.tendon_limit,
        ]
        other_geoms = self._other_collision_geoms()
        hand_geoms = list(n.collision_geom_names)
        if cfg.collision_avoidance and other_geoms:
            self.limits.append(
                mink.CollisionAvoidanceLimit(
                    m,
                    geom_pairs=[(hand_geoms, other_geoms)],
                    minimum_distance_from_collisions=cfg.collision_min_distance,
                    collision_detection_distance=cfg.collision_detection_distance,
                )
            )
        joints = ObjectJoints.of(m, obj)
        self._obj_qadr, self._obj_lo, self._obj_hi = joints.qadr, joints.lo, joints.hi
        self.object_terms: ObjectTerms | None = None
        self.contact_task: ContactTask | None = None
        self.penetration_task: PenetrationTask | None = None
        if obj is not None and cfg.mode == "object":
            mode = ObjectMode.build(m, n, obj, cfg, self.limits)
            self.object_terms = mode.terms
            self.contact_task = mode.contact_task
            self.penetration_task = mode.penetration_task
        frozen = np.flatnonzero(~hand_dofs).tolist()
        self.constraints: list[mink.Task] = [mink.DofFreezingTask(m, frozen)] if frozen else []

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

    def _other_collision_geoms(self) -> list[str]:
        m = self.model
        hand = set(self.names.geom_names)
        out = []
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            if name and name not in hand and (m.geom_contype[g] or m.geom_conaffinity[g]):
                out.append(name)
        return out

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

    def _iterate(
        self, iters: int, step_tol: float | None = None, free: bool = False
    ) -> tuple[int, bool]:
        """Runs up to ``iters`` IK steps from the current configuration.

        Args:
            iters: most steps.
            step_tol: adaptive-stop threshold (m); ``config.step_tol`` if None.
            free: without the collision limit and the contact task (joint and tendon limits
                only).

        Returns:
            (steps taken, whether every step was solved).
        """
        cfg = self.config
        tol = cfg.step_tol if step_tol is None else step_tol
        limits = self.limits[:2] if free else self.limits
        tasks = [*self._keypoint_tasks, self.orientation_task, self.posture_task]
        if not free and self.contact_task is not None and self.contact_task.active.any():
            tasks.append(self.contact_task)
        if not free and self.penetration_task is not None and self._penetrating:
            tasks.append(self.penetration_task)
        if self.frame_task_set is not None:
            target = self.keypoint_task.target
            assert target is not None, "_set_targets runs before _iterate"
            self.frame_task_set.set_target(target, self.configuration)
        sites = self.configuration.data.site_xpos
        before = sites[self._site_ids]
        for it in range(iters):
            try:
                v = mink.solve_ik(
                    self.configuration, tasks, 1.0, cfg.solver, damping=cfg.damping,
                    limits=limits, constraints=self.constraints,
                )  # fmt: skip
            except mink.NoSolutionFound:
                return it, False
            if not np.isfinite(v).all():
                return it, False
            self.configuration.integrate_inplace(v, 1.0)
            after = sites[self._site_ids]
            # Adaptive stop: the step moved no keypoint site by more than step_tol.
            if np.abs(after - before).max() < tol:
                return it + 1, True
            before = after
        return iters, True

    def _cold_start_object(self) -> tuple[int, bool]:
        """The ``"object"`` mode's first frame: converge free, then with the object.

        From the wrist alignment the fingers must curl round the part, which the collision
        limit forbids (the plain mode's cold start stops there, up to 40 mm off, and the next
        frames take 20-60 frames to catch up): the hand is first converged to the keypoints
        without the collision limit (``lm_damping`` ``object_init_lm_damping``, adaptive stop
        at ``object_init_step_tol``), then refined with the collision limit and the contact
        targets (up to ``init_iters`` steps).

        Returns:
            (steps taken, whether every step was solved).
        """
        cfg = self.config
        task = self.keypoint_task
        lm = task.lm_damping
        task.lm_damping = cfg.object_init_lm_damping
        try:
            free, ok = self._iterate(cfg.init_iters, cfg.object_init_step_tol, free=True)
        finally:
            task.lm_damping = lm
        if not ok:
            return free, False
        refined, ok = self._iterate(cfg.init_iters, cfg.object_init_step_tol)
        # Push out what the free convergence left inside the part (the adaptive stop sees
        # keypoints only), a few steps at a time, up to init_iters more.
        pushed = 0
        while ok and pushed < cfg.init_iters and self._check_penetration():
            more, ok = self._iterate(PUSH_OUT_STEPS, 0.0)
            pushed += more
        return free + refined + pushed, ok

    def _check_penetration(self) -> bool:
        """Whether a hand geom is deeper than ``PENETRATION_TOLERANCE`` in the scene (or in
        another hand geom); sets whether the next steps include the push-out task."""
        pen = self.penetration_task
        if pen is None:
            return False
        dist, _ = pen.overlaps(self.configuration)
        self._penetrating = bool(len(dist) and dist.min() < -PENETRATION_TOLERANCE)
        return self._penetrating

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
            iters, ok = self._iterate(self.config.max_iters, tol)
        else:
            self.regularisation.set(None)
            self.configuration.update(self.aligned_configuration(targets))
            if self.object_terms is None:
                iters, ok = self._iterate(self.config.init_iters)
            else:
                iters, ok = self._cold_start_object()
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
        self._iterate(iterations)
        pos = self.keypoint_task.positions(self.configuration)
        return float(np.linalg.norm(pos - targets, axis=1).mean())
