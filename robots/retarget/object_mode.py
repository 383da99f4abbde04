"""The ``"object"`` retargeting mode's terms of one frame solver, built together.

With an object in the solver's model (:mod:`robots.retarget.object_terms`): the collision limit
becomes MuJoCo's own detection of object, floor and finger-against-finger pairs
(:class:`~robots.retarget.object_terms.MarginCollisionLimit`; the plain mode's geom-pair limit
lets a pinch put the thumb inside the index, which the physics then flings apart), a push-out task
for hand geoms found inside the scene, and contact targets on the moved part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

from haoi_envs.mjcf import OBJECT_PREFIX
from robots.retarget.config import RetargetConfig
from robots.retarget.hand_contacts import HandContacts
from robots.retarget.hand_index import model_ids
from robots.retarget.object_terms import (
    ContactTask,
    MarginCollisionLimit,
    ObjectTerms,
    PenetrationTask,
)
from robots.shadow.names import ShadowNames

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject


@dataclass(frozen=True)
class ObjectJoints:
    """The object's joints in the solver's model.

    Attributes:
        qadr: (J,) qpos addresses (empty without an object).
        lo: (J,) lower limits (``-inf`` where unlimited), rad or m.
        hi: (J,) upper limits.
    """

    qadr: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel, obj: ArticulatedObject | None) -> ObjectJoints:
        """The joints of ``obj`` attached with :data:`OBJECT_PREFIX` (none for ``None``)."""
        if obj is None:
            return cls(np.zeros(0, dtype=int), np.zeros(0), np.zeros(0))
        names = tuple(f"{OBJECT_PREFIX}{j.name}" for j in obj.joints)
        ids = model_ids(model, mujoco.mjtObj.mjOBJ_JOINT, names, "joint")
        limited = model.jnt_limited[ids].astype(bool)
        return cls(
            model.jnt_qposadr[ids],
            np.where(limited, model.jnt_range[ids, 0], -np.inf),
            np.where(limited, model.jnt_range[ids, 1], np.inf),
        )


@dataclass(frozen=True)
class ObjectMode:
    """The object mode's terms.

    Attributes:
        terms: the object's geometry and the contact plan's maps.
        contact_task: the contact targets on the moved part.
        penetration_task: the push-out of hand geoms inside the scene.
    """

    terms: ObjectTerms
    contact_task: ContactTask
    penetration_task: PenetrationTask

    @classmethod
    def build(
        cls,
        model: mujoco.MjModel,
        names: ShadowNames,
        obj: ArticulatedObject,
        config: RetargetConfig,
        limits: list[mink.Limit],
    ) -> ObjectMode:
        """The terms for ``obj`` in ``model``; replaces the geom-pair collision limit
        (``limits[2]``, when there is one) with MuJoCo's detection."""
        hand_ids = model_ids(model, mujoco.mjtObj.mjOBJ_GEOM, tuple(names.collision_geom_names),
                             "geom")  # fmt: skip
        # One detection per configuration, shared by the limit and the push-out.
        contacts = HandContacts(model, hand_ids, config.object_detection_distance)
        if len(limits) > 2:
            limits[2] = MarginCollisionLimit(contacts, config.collision_min_distance)
        terms = ObjectTerms(model, names, obj, config.contact_distance, config.contact_gap)
        contact = ContactTask(
            model, terms.robot_body, terms.robot_p0, terms.robot_p1, config.contact_weight,
            config.robust_delta,
        )  # fmt: skip
        return cls(terms, contact, PenetrationTask(contacts, config.penetration_weight))
