"""The problem set-up of the per-frame solver: the tasks, limits and constraints of one frame's QP.

:class:`IKProblem` builds, for one model holding the ShadowHand (and possibly an object), what
each differential-IK step of :class:`~robots.retarget.frame_solver.FrameSolver` stacks:

- the keypoint task (:class:`~robots.retarget.keypoint_task.KeypointTask`, or 21
  position-only ``mink.FrameTask`` with ``keypoint_task="frame_tasks"``), with a cost per
  keypoint group;
- the palm orientation task (a ``mink.FrameTask``, orientation only);
- the posture and smoothing regularisation
  (:class:`~robots.retarget.regularisation.Regularisation`, one ``mink.PostureTask``);
- the limits: joint ranges, the J1/J0 coupling tendons
  (:class:`~robots.retarget.tendon_limit.TendonLimit`) and, when the model holds other
  collision geoms, a collision limit (the geom-pair ``mink.CollisionAvoidanceLimit``, or the
  ``"object"`` mode's MuJoCo detection);
- ``mink.DofFreezingTask`` constraints on the other bodies' dofs;
- in the ``"object"`` mode with an object, the contact and push-out tasks
  (:class:`~robots.retarget.object_mode.ObjectMode`).

Which of them a step includes is :meth:`IKProblem.stack`; the steps themselves are
:mod:`robots.retarget.solve_loop`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

from haoi_envs.constants import KEYPOINT_GROUPS
from robots.retarget.config import RetargetConfig
from robots.retarget.frame_task_set import FrameTaskSet
from robots.retarget.hand_index import HandIndex
from robots.retarget.keypoint_task import KeypointTask
from robots.retarget.object_mode import ObjectMode
from robots.retarget.object_terms import ContactTask, ObjectTerms, PenetrationTask
from robots.retarget.regularisation import Regularisation
from robots.retarget.tendon_limit import TendonLimit
from robots.shadow.names import ShadowNames

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject


def other_collision_geoms(model: mujoco.MjModel, names: ShadowNames) -> list[str]:
    """The names of the model's collision geoms that are not the hand's (an object, a floor).

    Args:
        model: the model holding the hand.
        names: the hand's names in ``model``.

    Returns:
        The geom names, in geom id order (geoms without a name are left out).
    """
    hand = set(names.geom_names)
    out = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if name and name not in hand and (model.geom_contype[g] or model.geom_conaffinity[g]):
            out.append(name)
    return out


@dataclass(frozen=True)
class IKProblem:
    """The terms of one frame's QP (see the module docstring).

    Attributes:
        keypoint_task: the 21 keypoint sites' stacked task (its target and positions are read
            even with ``keypoint_task="frame_tasks"``).
        frame_task_set: the 21 ``mink.FrameTask`` of ``keypoint_task="frame_tasks"``, or None.
        keypoint_tasks: the keypoint tasks a step stacks (``[keypoint_task]`` or the 21 frame
            tasks).
        orientation_task: the palm site's orientation task.
        regularisation: posture and smoothing (its ``task`` is stacked).
        tendon_limit: the coupling tendons' limit.
        limits: joint ranges, tendons, then the collision limit when there is one.
        constraints: the frozen dofs of the other bodies (empty when the hand is alone).
        object_terms: the ``"object"`` mode's geometry and contact maps, or None.
        contact_task: the ``"object"`` mode's contact targets, or None.
        penetration_task: the ``"object"`` mode's push-out, or None.
    """

    keypoint_task: KeypointTask
    frame_task_set: FrameTaskSet | None
    keypoint_tasks: list[mink.Task]
    orientation_task: mink.FrameTask
    regularisation: Regularisation
    tendon_limit: TendonLimit
    limits: list[mink.Limit]
    constraints: list[mink.Task]
    object_terms: ObjectTerms | None
    contact_task: ContactTask | None
    penetration_task: PenetrationTask | None

    @classmethod
    def build(
        cls,
        model: mujoco.MjModel,
        names: ShadowNames,
        index: HandIndex,
        q_neutral: np.ndarray,
        config: RetargetConfig,
        obj: ArticulatedObject | None = None,
    ) -> IKProblem:
        """Builds the terms.

        Args:
            model: the model holding the hand.
            names: the hand's names in ``model``.
            index: the hand's addresses in ``model``.
            q_neutral: (nq,) the neutral configuration (the posture target), m / rad.
            config: the settings (weights, gains, distances, mode).
            obj: the object in ``model``; with ``config.mode == "object"`` it adds the object
                mode's terms.

        Returns:
            The problem.
        """
        cfg, m = config, model
        weights = np.zeros(21)
        for group, w in cfg.group_weights.items():
            weights[list(KEYPOINT_GROUPS[group])] = w
        keypoint_task = KeypointTask(
            m, index.site_ids, weights, lm_damping=cfg.lm_damping, robust_delta=cfg.robust_delta
        )
        frame_task_set: FrameTaskSet | None = None
        keypoint_tasks: list[mink.Task] = [keypoint_task]
        if cfg.keypoint_task == "frame_tasks":
            frame_task_set = FrameTaskSet(m, index.site_ids, weights, cfg.lm_damping)
            keypoint_tasks = list(frame_task_set.tasks)
        orientation_task = mink.FrameTask(
            names.palm_site, "site", position_cost=0.0, orientation_cost=cfg.orientation_weight
        )
        hand_dofs = np.zeros(m.nv, dtype=bool)
        hand_dofs[index.dofadr] = True
        regularisation = Regularisation(
            m, index.qadr, index.dofadr, q_neutral, cfg.posture_weight, cfg.smoothing_weight,
            cfg.smoothing_weight_translation,
        )  # fmt: skip
        tendon_limit = TendonLimit(m, list(index.tendon_ids), gain=cfg.limit_gain)
        limits: list[mink.Limit] = [mink.ConfigurationLimit(m, gain=cfg.limit_gain), tendon_limit]
        other_geoms = other_collision_geoms(m, names)
        if cfg.collision_avoidance and other_geoms:
            limits.append(
                mink.CollisionAvoidanceLimit(
                    m,
                    geom_pairs=[(list(names.collision_geom_names), other_geoms)],
                    minimum_distance_from_collisions=cfg.collision_min_distance,
                    collision_detection_distance=cfg.collision_detection_distance,
                )
            )
        mode = None
        if obj is not None and cfg.mode == "object":
            mode = ObjectMode.build(m, names, obj, cfg, limits)
        frozen = np.flatnonzero(~hand_dofs).tolist()
        return cls(
            keypoint_task=keypoint_task,
            frame_task_set=frame_task_set,
            keypoint_tasks=keypoint_tasks,
            orientation_task=orientation_task,
            regularisation=regularisation,
            tendon_limit=tendon_limit,
            limits=limits,
            constraints=[mink.DofFreezingTask(m, frozen)] if frozen else [],
            object_terms=None if mode is None else mode.terms,
            contact_task=None if mode is None else mode.contact_task,
            penetration_task=None if mode is None else mode.penetration_task,
        )

    def stack(self, free: bool, penetrating: bool) -> tuple[list[mink.Task], list[mink.Limit]]:
        """The tasks and limits of the next steps.

        Args:
            free: without the collision limit, the contact task and the push-out (joint and
                tendon limits only).
            penetrating: include the push-out task (when there is one and not ``free``).

        Returns:
            (tasks, limits): the keypoint, orientation and regularisation tasks, then the
            contact task while a contact is active, then the push-out task.
        """
        limits = self.limits[:2] if free else self.limits
        tasks = [*self.keypoint_tasks, self.orientation_task, self.regularisation.task]
        if not free and self.contact_task is not None and self.contact_task.active.any():
            tasks.append(self.contact_task)
        if not free and self.penetration_task is not None and penetrating:
            tasks.append(self.penetration_task)
        return tasks, limits
