"""Retargeting MANO-like hand keypoints to the floating ShadowHand with mink.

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
- a ``mink.PostureTask`` that holds two quadratic regularisers in one task (their sum is a
  single quadratic): a small pull of the 24 Shadow joints toward the neutral (flat) hand, and a
  pull of every hand dof toward the previous frame's solution (temporal smoothing). With costs
  ``p`` and ``s`` per dof, ``p^2 |q - q_n|^2 + s^2 |q - q_prev|^2`` equals, up to a constant,
  ``(p^2 + s^2) |q - q*|^2`` with ``q* = (p^2 q_n + s^2 q_prev) / (p^2 + s^2)``;
- limits: ``mink.ConfigurationLimit`` (joint ranges),
  :class:`~robots.retarget.tendon_limit.TendonLimit` (the J1/J0 coupling tendons) and, when the
  model holds other collision geoms (an object), ``mink.CollisionAvoidanceLimit``; the other
  bodies' dofs are frozen with ``mink.DofFreezingTask`` constraints.

Each frame starts from the previous frame's solution (warm start) and stops after ``max_iters``
steps or as soon as a step moved no keypoint site by more than ``step_tol`` (adaptive stop). The
first valid frame starts from an analytic wrist alignment (base pose from the keypoint wrist
frame, flat fingers) and gets up to ``init_iters`` steps.

Modes (``RetargetConfig.mode``): ``"keypoints"`` (the default) is the above; ``"object"`` adds,
when the retargeter's model holds an object (``obj``) and :meth:`Retargeter.retarget` gets the
sequence's object joint values, the terms of :mod:`robots.retarget.object_terms`: the object posed
at each frame's joint values (MuJoCo-detected collision and finger-against-finger limits), a
converged and penetration-free first frame, the hand carried with the part to where the replay
starts it, contact targets on the moved part's surface where the human's fingers touched it, and
a press of the contacting fingers into it. Without an object it is the plain mode.

Targets: ``t_i = w + s (k_i - w)`` with ``k`` the world-frame keypoints, ``w`` the wrist keypoint
and ``s`` the human-to-robot scale: the hand is scaled about the wrist, the wrist goes where the
human's was. Errors are distances from the robot's keypoint sites to these targets, in metres
(robot scale; divide by ``scale`` for the human's).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

from haoi_envs.constants import KEYPOINT_GROUPS
from haoi_envs.errors import InvalidChoiceError
from haoi_envs.model_names import name_ids
from robots.retarget.config import RetargetConfig
from robots.retarget.errors import RetargetInputError
from robots.retarget.frame_task_set import FrameTaskSet
from robots.retarget.frames import to_world
from robots.retarget.inputs import check_keypoints, load_input, mano_keypoints
from robots.retarget.keypoint_task import KeypointTask
from robots.retarget.object_terms import (
    ContactPlan,
    ContactTask,
    MarginCollisionLimit,
    ObjectTerms,
    PenetrationTask,
)
from robots.retarget.result import RetargetResult
from robots.retarget.scale import calibrate_scale
from robots.retarget.tendon_limit import TendonLimit
from robots.retarget.wrist_frame import euler_xyz, wrist_frame
from robots.shadow.model import DEFAULT_PREFIX, build_shadow_model, shadow_names
from robots.shadow.names import ShadowNames

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

FIT_SCALE_RANGE = (0.85, 1.15)
"""``scale_method="fit"`` searches this range of factors around the bone-length scale."""
FIT_EVALUATIONS = 10
"""Golden-section evaluations of ``scale_method="fit"``."""
FIT_ITERS = 25
"""Cold-start iterations per subsampled frame when fitting the scale."""
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
PENETRATION_TOLERANCE = 5e-4
"""``"object"`` mode: the first frame is pushed out of the scene until no hand geom is deeper
than this (m), within ``init_iters`` steps."""
PUSH_OUT_STEPS = 5
"""Steps between the penetration checks of that push-out."""


@dataclass(frozen=True)
class _ObjectContext:
    """Per-sequence data of the ``"object"`` mode.

    Attributes:
        q: (T, J) object joint values the IK poses the object at, rad or m.
        poses: (T, 4, 4) the moved part's poses at ``q``.
        targets: (T, 21, 3) keypoint targets for the IK (carried with the part), m.
        carried: whether ``targets`` differ from the plain ones.
        plan: the contact targets, in the moved part's frame.
    """

    q: np.ndarray
    poses: np.ndarray
    targets: np.ndarray
    carried: bool
    plan: ContactPlan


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


def _ids(
    model: mujoco.MjModel, obj: mujoco.mjtObj, names: tuple[str, ...], what: str
) -> np.ndarray:
    try:
        return name_ids(model, obj, names)
    except InvalidChoiceError as e:
        raise RetargetInputError(
            f"the model has no {what} {e.value!r}: is it a ShadowHand model built with this prefix?"
        ) from e


class Retargeter:
    """Fits the floating ShadowHand to MANO-like hand keypoints, frame by frame.

    Example::

        rt = Retargeter(RetargetConfig(input_frame="camera"))
        result = rt.retarget(keypoints)  # (T, 21, 3) metres
        result.save("out/retarget.npz")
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
            obj: the object in ``model`` (attached with prefix ``"obj/"``), needed by the
                ``"object"`` mode (:mod:`robots.retarget.object_terms`).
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

        joint_ids = _ids(m, mujoco.mjtObj.mjOBJ_JOINT, n.joint_names, "joint")
        self._qadr = m.jnt_qposadr[joint_ids]
        self._dofadr = m.jnt_dofadr[joint_ids]
        self._site_ids = _ids(m, mujoco.mjtObj.mjOBJ_SITE, n.keypoint_site_names, "site")
        self._palm_id = int(_ids(m, mujoco.mjtObj.mjOBJ_SITE, (n.palm_site,), "site")[0])
        act_ids = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n.actuator_names, "actuator")
        self._act_qadr = m.jnt_qposadr[m.actuator_trnid[act_ids, 0]]
        self._ctrl_range = m.actuator_ctrlrange[act_ids].copy()
        self._ctrl_limited = m.actuator_ctrllimited[act_ids].astype(bool)
        tendon_ids = _ids(m, mujoco.mjtObj.mjOBJ_TENDON, n.coupling_tendon_names, "tendon")

        self.configuration = mink.Configuration(m)
        self._q_neutral = m.qpos0.copy()
        self._q_neutral[self._qadr] = 0.0
        lo, hi = m.jnt_range[joint_ids, 0], m.jnt_range[joint_ids, 1]
        limited = m.jnt_limited[joint_ids].astype(bool)
        self._q_neutral[self._qadr] = np.where(limited, np.clip(0.0, lo, hi), 0.0)
        self._q_lo = np.where(limited, lo, -np.inf)
        self._q_hi = np.where(limited, hi, np.inf)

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
        self._posture_cost = np.zeros(m.nv)  # (nv,), 1/rad
        self._posture_cost[self._dofadr[6:]] = cfg.posture_weight
        self._smooth_cost = np.zeros(m.nv)  # (nv,), 1/m for the slides, 1/rad otherwise
        self._smooth_cost[self._dofadr[:3]] = cfg.smoothing_weight_translation
        self._smooth_cost[self._dofadr[3:]] = cfg.smoothing_weight
        p2, s2 = self._posture_cost**2, self._smooth_cost**2
        self._blend_cost = np.sqrt(p2 + s2)
        with np.errstate(invalid="ignore", divide="ignore"):
            self._blend_posture = np.where(p2 + s2 > 0, p2 / (p2 + s2), 0.0)
        self.posture_task = mink.PostureTask(m, cost=self._posture_cost)
        self.posture_task.set_target(self._q_neutral)

        self.tendon_limit = TendonLimit(m, list(tendon_ids), gain=cfg.limit_gain)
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
        self._obj_qadr = np.zeros(0, dtype=int)
        self._obj_lo = self._obj_hi = np.zeros(0)
        if obj is not None:
            obj_ids = _ids(
                m, mujoco.mjtObj.mjOBJ_JOINT, tuple(f"obj/{j.name}" for j in obj.joints), "joint"
            )
            self._obj_qadr = m.jnt_qposadr[obj_ids]
            limited = m.jnt_limited[obj_ids].astype(bool)
            self._obj_lo = np.where(limited, m.jnt_range[obj_ids, 0], -np.inf)
            self._obj_hi = np.where(limited, m.jnt_range[obj_ids, 1], np.inf)
        self.object_terms: ObjectTerms | None = None
        self.contact_task: ContactTask | None = None
        self.penetration_task: PenetrationTask | None = None
        if obj is not None and cfg.mode == "object":
            geom = mujoco.mjtObj.mjOBJ_GEOM

            hand_ids = _ids(m, geom, tuple(n.collision_geom_names), "geom")
            if len(self.limits) > 2:
                # Object, floor and finger-against-finger pairs in one limit from MuJoCo's
                # collision detection (the plain mode lets a pinch put the thumb inside the
                # index, which the physics then flings apart).
                self.limits[2] = MarginCollisionLimit(
                    m, hand_ids, cfg.object_detection_distance, cfg.collision_min_distance
                )
            self.penetration_task = PenetrationTask(m, hand_ids, cfg.penetration_weight)
            self.object_terms = ObjectTerms(m, n, obj, cfg.contact_distance, cfg.contact_gap)
            t = self.object_terms
            self.contact_task = ContactTask(
                m, t.robot_body, t.robot_p0, t.robot_p1, cfg.contact_weight, cfg.robust_delta
            )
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

    def _set_regularisation(self, q_prev: np.ndarray | None) -> None:
        """Posture only (``q_prev`` None) or posture and smoothing toward ``q_prev`` (nq,)."""
        if q_prev is None:
            self.posture_task.set_cost(self._posture_cost)
            self.posture_task.set_target(self._q_neutral)
            return
        target = q_prev.copy()
        adr = self._qadr
        w = self._blend_posture[self._dofadr]
        target[adr] = w * self._q_neutral[adr] + (1.0 - w) * q_prev[adr]
        self.posture_task.set_cost(self._blend_cost)
        self.posture_task.set_target(target)

    def _other_collision_geoms(self) -> list[str]:
        m = self.model
        hand = set(self.names.geom_names)
        out = []
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            if name and name not in hand and (m.geom_contype[g] or m.geom_conaffinity[g]):
                out.append(name)
        return out

    def _object_context(
        self,
        keypoints: np.ndarray,
        targets: np.ndarray,
        object_q: np.ndarray | None,
        object_start: np.ndarray | None,
    ) -> _ObjectContext | None:
        """The ``"object"`` mode's per-sequence data, or None (plain retargeting).

        Args:
            keypoints: (T, 21, 3) world (object-frame) human keypoints, unscaled, m.
            targets: (T, 21, 3) the scaled keypoint targets, m.
            object_q: (T, J) source object joint values, or None.
            object_start: (J,) the replay's start joint values, or None.
        """
        terms = self.object_terms
        if terms is None or object_q is None:
            return None
        num, nj = len(targets), len(self._obj_qadr)
        q = np.asarray(object_q, dtype=np.float64)
        if q.shape != (num, nj) or not np.isfinite(q).all():
            raise RetargetInputError(
                f"object_q must be finite with shape ({num}, {nj}) (frames, object joints), got "
                f"{q.shape}"
            )
        start = None
        if object_start is not None and self.config.carry_to_start:
            start = np.asarray(object_start, dtype=np.float64)
            if start.shape != (nj,) or not np.isfinite(start).all():
                raise RetargetInputError(
                    f"object_start must be ({nj},) finite joint values, got {start.shape}"
                )
        part = terms.moved_part(q)
        q_ik = terms.anticipated_q(q, start)
        src_poses = terms.part_poses(part, q)
        ik_poses = src_poses if start is None else terms.part_poses(part, q_ik)
        carried = start is not None and not np.allclose(q_ik, q)
        ik_targets = terms.carry(targets, src_poses, ik_poses) if carried else targets
        plan = terms.contact_plan(keypoints, src_poses, part)
        return _ObjectContext(q_ik, ik_poses, ik_targets, carried, plan)

    def _pressed(
        self, ctx: _ObjectContext, f: int, sol: FrameSolution, targets: np.ndarray
    ) -> FrameSolution:
        """The frame's solution with the contacting fingers pressed ``contact_press`` into the
        part (:meth:`ObjectTerms.press_offsets`), errors against the plain targets."""
        terms, task, cfg = self.object_terms, self.contact_task, self.config
        assert terms is not None and task is not None
        qpos = sol.qpos
        idx = np.flatnonzero(task.active)
        # Ramped in over the first frames: the env starts the hand at frame 0, where a pressed
        # finger would start inside the part and be kicked out with it.
        depth = cfg.contact_press * min(1.0, f / max(cfg.contact_press_ramp, 1))
        if depth > 0 and len(idx):
            jac = task.jacobians(self.configuration, idx)
            normals = ctx.plan.normal_local[f, idx] @ ctx.poses[f][:3, :3].T
            dv = terms.press_offsets(jac, normals, idx, depth)
            qpos = qpos + dv[self._dofadr]
            qpos[6:] = np.clip(qpos[6:], self._q_lo[6:], self._q_hi[6:])
        return replace(sol, qpos=qpos, error=np.linalg.norm(sol.robot_keypoints - targets, axis=1))

    def _set_object_frame(self, ctx: _ObjectContext, f: int) -> None:
        """Poses the object at frame f, sets the frame's contact targets, and includes the
        push-out task in the frame's steps if the part moved into the hand."""
        self.set_object_q(ctx.q[f])
        self._penetrating = False
        if self._has_solution:  # the part moved into the hand: push out in this frame's steps
            self._check_penetration()
        terms, task = self.object_terms, self.contact_task
        assert terms is not None and task is not None
        plan = ctx.plan
        pose = ctx.poses[f]
        world = plan.target_local[f] @ pose[:3, :3].T + pose[:3, 3]
        task.set_contacts(world, plan.active[f])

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
        """Forward kinematics: the keypoint sites for hand joint positions.

        Args:
            qpos: (..., 30) hand joint positions (``names.joint_names`` order); the model's other
                coordinates stay at ``qpos0``.

        Returns:
            (..., 21, 3) keypoint sites in the world frame, metres.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        flat = qpos.reshape(-1, len(self._qadr))
        data = mujoco.MjData(self.model)
        out = np.zeros((len(flat), 21, 3))
        for i, q in enumerate(flat):
            data.qpos[self._qadr] = q
            mujoco.mj_kinematics(self.model, data)
            out[i] = data.site_xpos[self._site_ids]
        return out.reshape(*qpos.shape[:-1], 21, 3)

    def ctrl_from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """Position-actuator targets for hand joint positions.

        Args:
            qpos: (..., 30) hand joint positions (``names.joint_names`` order).

        Returns:
            (..., 26) targets in ``names.actuator_names`` order, clipped to the control ranges.
        """
        full = np.zeros((*np.shape(qpos)[:-1], self.model.nq))
        full[..., self._qadr] = qpos
        ctrl = full[..., self._act_qadr]
        lo = np.where(self._ctrl_limited, self._ctrl_range[:, 0], -np.inf)
        hi = np.where(self._ctrl_limited, self._ctrl_range[:, 1], np.inf)
        return np.clip(ctrl, lo, hi)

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
            self._set_regularisation(q_prev)
            if self._q_prev2 is not None and self.config.prediction > 0:
                q_pred = q_prev + self.config.prediction * (q_prev - self._q_prev2)
                q_pred[self._qadr] = np.clip(q_pred[self._qadr], self._q_lo, self._q_hi)
                self.configuration.update(q_pred)
            tol = None if self.object_terms is None else self.config.object_step_tol
            iters, ok = self._iterate(self.config.max_iters, tol)
        else:
            self._set_regularisation(None)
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

    def step(self, keypoints: np.ndarray) -> FrameSolution:
        """Streams one frame of world-frame keypoints (scaled here, warm-started).

        The scale is ``config.scale``, the one of the last :meth:`retarget` call, or else
        calibrated on this frame's bone lengths.

        Args:
            keypoints: (21, 3) world-frame human keypoints, metres.

        Returns:
            The frame's solution.
        """
        kp = np.asarray(keypoints, dtype=np.float64)
        if kp.shape != (21, 3):
            raise RetargetInputError(
                f"a frame of keypoints must have shape (21, 3), got {kp.shape}"
            )
        if self.scale is None and np.isfinite(kp).all():
            self.scale = calibrate_scale(kp, self.rest_keypoints)
        return self.solve_frame(self.scaled_targets(kp[None], self.scale or 1.0)[0])

    # ------------------------------------------------------------------ sequences

    @staticmethod
    def scaled_targets(keypoints: np.ndarray, scale: float) -> np.ndarray:
        """Targets ``w + s (k - w)``: the hand scaled about its wrist.

        Args:
            keypoints: (T, 21, 3) world-frame keypoints, metres.
            scale: human-to-robot scale.

        Returns:
            (T, 21, 3) targets, metres.
        """
        wrist = keypoints[:, :1]
        return wrist + scale * (keypoints - wrist)

    def calibrate(self, keypoints: np.ndarray) -> float:
        """The human-to-robot scale for a world-frame sequence (``config.scale_method``).

        Args:
            keypoints: (T, 21, 3) world-frame keypoints, metres (invalid frames allowed).

        Returns:
            The scale.
        """
        valid = np.isfinite(keypoints).all(axis=(1, 2))
        if not valid.any():
            raise RetargetInputError("every frame has missing or non-finite keypoints")
        scale = calibrate_scale(keypoints[valid], self.rest_keypoints)
        if self.config.scale_method == "fit":
            scale = self._fit_scale(keypoints[valid], scale)
        return scale

    def _fit_scale(self, keypoints: np.ndarray, scale0: float) -> float:
        idx = np.unique(
            np.linspace(0, len(keypoints) - 1, self.config.fit_frames).round().astype(int)
        )
        sample = keypoints[idx]

        def cost(s: float) -> float:
            errs = []
            for targets in self.scaled_targets(sample, s):
                if not self._set_targets(targets):
                    continue
                self._has_solution = False
                self._set_regularisation(None)
                self.configuration.update(self.aligned_configuration(targets))
                self._iterate(FIT_ITERS)
                pos = self.keypoint_task.positions(self.configuration)
                errs.append(np.linalg.norm(pos - targets, axis=1).mean())
            return float(np.mean(errs)) if errs else float("inf")

        a, b = scale0 * FIT_SCALE_RANGE[0], scale0 * FIT_SCALE_RANGE[1]
        c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
        fc, fd = cost(c), cost(d)
        for _ in range(FIT_EVALUATIONS - 2):
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - GOLDEN * (b - a)
                fc = cost(c)
            else:
                a, c, fc = c, d, fd
                d = a + GOLDEN * (b - a)
                fd = cost(d)
        self.reset()
        return float(c if fc < fd else d)

    def retarget(
        self,
        keypoints: np.ndarray,
        input_frame: str | None = None,
        object_q: np.ndarray | None = None,
        object_start: np.ndarray | None = None,
    ) -> RetargetResult:
        """Retargets a whole keypoint sequence (cold start on its first valid frame).

        Args:
            keypoints: (T, 21, 3) or (21, 3) human keypoints, MANO-21 order, metres, in
                ``input_frame``; NaN marks missing keypoints (the frame is held and flagged).
            input_frame: ``"world"``, ``"camera"`` or ``"wrist"``; ``config.input_frame`` if None.
            object_q: (T, J) the object's joint values per frame (rad or m) in the source,
                used by the ``"object"`` mode (:mod:`robots.retarget.object_terms`); None keeps
                the object at rest. The plain mode ignores it.
            object_start: (J,) where the replay starts the object (the task's ``start``), if
                not at ``object_q[0]``: the ``"object"`` mode carries the hand with the moved
                part to it (fading out as the joint reaches the source's end).

        Returns:
            The retargeted trajectory.

        Raises:
            RetargetInputError: on a wrong shape, or if no frame is valid.
        """
        kp = check_keypoints(keypoints)
        frame = input_frame or self.config.input_frame
        world = to_world(kp, frame, self.config.placement)
        t0 = time.perf_counter()
        self.scale = self.config.scale if self.config.scale is not None else self.calibrate(world)
        calibration_time = time.perf_counter() - t0
        targets = self.scaled_targets(world, self.scale)
        frames = wrist_frame(targets)  # (T, 3, 3)

        self.reset()
        num = len(targets)
        qpos = np.zeros((num, len(self._qadr)))
        robot = np.zeros((num, 21, 3))
        error = np.full((num, 21), np.nan)
        held = np.zeros(num, dtype=bool)
        invalid = np.zeros(num, dtype=bool)
        iterations = np.zeros(num, dtype=np.int64)
        frame_time = np.zeros(num)
        first_valid = None
        t0 = time.perf_counter()
        ctx = self._object_context(world, targets, object_q, object_start)
        ik_targets, ik_frames = targets, frames
        if ctx is not None:
            ik_targets = ctx.targets
            ik_frames = wrist_frame(ik_targets) if ctx.carried else frames
        for f in range(num):
            tf = time.perf_counter()
            if ctx is not None:
                self._set_object_frame(ctx, f)
            sol = self.solve_frame(ik_targets[f], ik_frames[f])
            if ctx is not None and not sol.held:
                sol = self._pressed(ctx, f, sol, targets[f])
            frame_time[f] = time.perf_counter() - tf
            qpos[f], robot[f], error[f] = sol.qpos, sol.robot_keypoints, sol.error
            held[f], invalid[f], iterations[f] = sol.held, sol.invalid, sol.iterations
            if first_valid is None and not sol.held:
                first_valid = f
        solve_time = time.perf_counter() - t0
        if first_valid is None:
            raise RetargetInputError(
                f"no frame of the {num} could be retargeted: every frame has missing, non-finite "
                f"or degenerate keypoints"
            )
        # Frames before the first solved one hold that first solution.
        qpos[:first_valid] = qpos[first_valid]
        robot[:first_valid] = robot[first_valid]
        return RetargetResult(
            qpos=qpos,
            joint_names=self.names.joint_names,
            ctrl=self.ctrl_from_qpos(qpos),
            actuator_names=self.names.actuator_names,
            keypoint_error=error,
            robot_keypoints=robot,
            target_keypoints=targets,
            held=held,
            invalid=invalid,
            iterations=iterations,
            frame_time_s=frame_time,
            scale=float(self.scale),
            solve_time_s=solve_time,
            calibration_time_s=calibration_time,
            input_frame=frame,
            config_json=self.config.to_json(),
        )

    def retarget_mano(
        self,
        rot: np.ndarray,
        pose: np.ndarray,
        trans: np.ndarray,
        shape: np.ndarray | None = None,
        input_frame: str = "world",
        object_q: np.ndarray | None = None,
        object_start: np.ndarray | None = None,
    ) -> RetargetResult:
        """Retargets a MANO-like parameter sequence (keypoints from ``haoi_envs.hand``).

        Args:
            rot: (T, 3) global axis-angle, radians.
            pose: (T, 45) axis-angle of MANO joints 1..15, radians.
            trans: (T, 3) wrist positions, metres.
            shape: (10,) shape coefficients or None.
            input_frame: frame the parameters are expressed in.
            object_q: (T, J) object joint values per frame (see :meth:`retarget`).
            object_start: (J,) the replay's start joint values (see :meth:`retarget`).

        Returns:
            The retargeted trajectory.
        """
        kp = mano_keypoints(rot, pose, trans, shape)
        return self.retarget(kp, input_frame, object_q, object_start)

    def retarget_file(
        self, path: str | os.PathLike, input_frame: str | None = None
    ) -> RetargetResult:
        """Retargets a ``.npy``/``.npz`` keypoint or MANO-parameter file
        (:func:`robots.retarget.inputs.load_input`).

        Args:
            path: the input file.
            input_frame: frame of the file's data; ``config.input_frame`` if None.

        Returns:
            The retargeted trajectory.
        """
        keypoints, _ = load_input(path)
        return self.retarget(keypoints, input_frame)
