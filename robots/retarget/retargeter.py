"""The sequence retargeter: MANO-like keypoint sequences to the floating ShadowHand with mink.

:class:`Retargeter` owns what spans frames: the human-to-robot scale (bone lengths, or the fit of
:func:`~robots.retarget.scale.fit_scale`), the input frame, the warm starts from frame to frame
(through its :class:`~robots.retarget.frame_solver.FrameSolver` base, which solves one frame), the
held frames and the ``"object"`` mode's per-sequence terms (the object posed at each frame, the
hand carried to the replay's start, contact targets and the press of the contacting fingers).
The IK problem itself is described in :mod:`robots.retarget.frame_solver`.

Targets: ``t_i = w + s (k_i - w)`` with ``k`` the world-frame keypoints, ``w`` the wrist keypoint
and ``s`` the human-to-robot scale: the hand is scaled about the wrist, the wrist goes where the
human's was. Errors are distances from the robot's keypoint sites to these targets, in metres
(robot scale; divide by ``scale`` for the human's).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace

import numpy as np

from robots.retarget.errors import RetargetInputError
from robots.retarget.frame_solver import FrameSolution, FrameSolver
from robots.retarget.frames import to_world
from robots.retarget.hole_hook import hooked_plan
from robots.retarget.inputs import check_keypoints, load_input, mano_keypoints
from robots.retarget.object_terms import ContactPlan
from robots.retarget.result import RetargetResult
from robots.retarget.scale import calibrate_scale, fit_scale, scaled_targets
from robots.retarget.wrist_frame import wrist_frame

__all__ = ["FrameSolution", "Retargeter"]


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


class Retargeter(FrameSolver):
    """Fits the floating ShadowHand to MANO-like hand keypoints, frame by frame.

    Construction is :class:`~robots.retarget.frame_solver.FrameSolver`'s (``config``, ``model``,
    ``names``, ``prefix``, ``obj``).

    Example::

        rt = Retargeter(RetargetConfig(input_frame="camera"))
        result = rt.retarget(keypoints)  # (T, 21, 3) metres
        result.save("out/retarget.npz")
    """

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
        if self.config.hole_hook:
            plan = hooked_plan(terms, plan, keypoints, q, src_poses, part, ik_poses)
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
            # The contact Jacobians of the frame's last IK step, one step before the solution:
            # the press is a first-order offset of a few millimetres, which that step's change
            # of the Jacobians does not matter to.
            last = task.last_jacobians
            if last is not None and np.array_equal(last[0], idx):
                jac = last[1]
            else:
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
        """Targets ``w + s (k - w)`` (:func:`robots.retarget.scale.scaled_targets`)."""
        return scaled_targets(keypoints, scale)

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
            scale = fit_scale(self, keypoints[valid], scale, self.config.fit_frames)
        return scale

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
