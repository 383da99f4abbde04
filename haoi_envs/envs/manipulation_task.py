"""The task of a manipulation episode: which joint, from where, to where, its sentence, and its
reward and success (the pattern of dm_control's ``Task.get_reward``), plus the observation layout.

The environment measures the simulation (:class:`Measurement`); the task turns the measurement and
the action into the reward, its parts and success (:meth:`ManipulationTask.get_reward`), weighted by
:class:`RewardWeights`. :func:`observation_layout` is the one place that names and sizes the
``state`` observation's entries.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from haoi_envs.constants import TASKS
from haoi_envs.errors import InvalidArgumentError, check_choice, nearest

DEFAULT_OPEN_FRACTION = 0.7
"""Goal of an "open" task (and start of a "close" task), as a fraction of the joint range."""

SUCCESS_TOLERANCE = {"revolute": math.radians(5.0), "prismatic": 0.02}
"""Distance to the goal (rad or m) within which the task counts as done."""

REWARD_PARTS = ("reward_reach", "reward_contact", "reward_joint", "reward_success", "reward_ctrl")
"""The reward parts each step's ``info`` holds, in order (see :class:`RewardWeights`)."""

NUM_KEYPOINTS = 21
"""Hand keypoints in the observation (MANO-21 order)."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights and shapes of the manipulation reward.

    ``reward = reach * reward_reach + contact * reward_contact + joint * reward_joint
    + success * reward_success + reward_ctrl``, with the parts (as in each step's ``info``):

    * ``reward_reach = 1 - tanh(reach_scale * d)`` in (0, 1], d the distance (m) from the centroid
      of the palm and the five fingertips to the target grasp region's centre;
    * ``reward_contact = min(n, contact_cap) / contact_cap`` in [0, 1], n the number of contacts
      between the hand and the moved part;
    * ``reward_joint``: progress of the moved joint from start (0) to goal (1), clipped to [-1, 1];
    * ``reward_success``: 1 within the task's tolerance of the goal, else 0;
    * ``reward_ctrl = -ctrl * |a|^2`` (already weighted), a the clipped action.

    The defaults give ``0.5 reach + 0.5 contact + 2 joint + 5 success - 0.01 |a|^2``.

    Attributes:
        reach: weight of ``reward_reach`` (reward per unit of the dimensionless reach term).
        contact: weight of ``reward_contact`` (reward per unit of the contact fraction).
        joint: weight of ``reward_joint`` (reward per unit of progress, i.e. per whole start-to-goal
            motion).
        success: weight of ``reward_success`` (reward per step spent within tolerance).
        ctrl: control cost, reward lost per unit of ``|a|^2`` (the action is in [-1, 1]^n,
            dimensionless).
        reach_scale: sharpness of the reach term, 1/m (at d = 1 / reach_scale the term is 0.24).
        contact_cap: contacts with the moved part for the full contact term (a positive integer).

    Raises:
        InvalidArgumentError: a weight that is not a finite number >= 0, a ``reach_scale`` that is
            not > 0, or a ``contact_cap`` that is not a positive integer.
    """

    reach: float = 0.5
    contact: float = 0.5
    joint: float = 2.0
    success: float = 5.0
    ctrl: float = 0.01
    reach_scale: float = 10.0
    contact_cap: int = 3

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "contact_cap":
                ok = isinstance(v, numbers.Integral) and not isinstance(v, bool) and int(v) >= 1
                if not ok:
                    raise InvalidArgumentError(
                        f"reward weight contact_cap must be a positive integer (contacts), got "
                        f"{v!r}"
                    )
                object.__setattr__(self, f.name, int(v))
                continue
            if not isinstance(v, numbers.Real) or isinstance(v, bool) or not math.isfinite(v):
                raise InvalidArgumentError(
                    f"reward weight {f.name} must be a finite number, got {v!r}"
                )
            v = float(v)
            if f.name == "reach_scale" and not v > 0:
                raise InvalidArgumentError(
                    f"reward weight reach_scale must be > 0 (1/m), got {v!r}"
                )
            if v < 0:
                hint = " (ctrl is a cost: reward_ctrl = -ctrl |a|^2)" if f.name == "ctrl" else ""
                raise InvalidArgumentError(f"reward weight {f.name} must be >= 0, got {v!r}{hint}")
            object.__setattr__(self, f.name, v)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The fields' names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RewardWeights:
        """Weights from a mapping of some fields (the others keep their defaults).

        Raises:
            InvalidArgumentError: an unknown field (the message names it and the valid ones) or
                an invalid value.
        """
        names = cls.names()
        unknown = [k for k in values if k not in names]
        if unknown:
            hints = [h for h in (nearest(str(k), names) for k in unknown) if h is not None]
            hint = f"; did you mean {', '.join(map(repr, hints))}?" if hints else ""
            raise InvalidArgumentError(
                f"unknown reward weight(s) {', '.join(map(repr, unknown))}; valid fields: "
                f"{', '.join(names)}{hint}"
            )
        return cls(**dict(values))

    @classmethod
    def coerce(cls, value: RewardWeights | Mapping[str, Any] | None) -> RewardWeights:
        """``value`` as weights: ``None`` gives the defaults, a mapping :meth:`from_dict`.

        Raises:
            InvalidArgumentError: neither weights, a mapping nor ``None``; or as
                :meth:`from_dict`.
        """
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return cls.from_dict(value)
        raise InvalidArgumentError(
            "reward_weights must be a RewardWeights, a dict of its fields "
            f"({', '.join(cls.names())}) or None, got {type(value).__name__}"
        )

    def to_dict(self) -> dict[str, float]:
        """The weights as a dict of field name to value (:meth:`from_dict`'s inverse)."""
        return dataclasses.asdict(self)


class Measurement(NamedTuple):
    """What the reward reads from the simulation after a step.

    Attributes:
        joint_value: the moved joint's value, rad or m.
        num_contacts: contacts between the hand and the moved part.
        reach_distance: distance from the palm-and-fingertip centroid to the target grasp region's
            centre, m.
    """

    joint_value: float
    num_contacts: int
    reach_distance: float


class Evaluation(NamedTuple):
    """The task's verdict on a step.

    Attributes:
        reward: the weighted sum of ``parts``.
        success: the moved joint is within the task's tolerance of its goal.
        joint_error: distance of the moved joint to its goal, rad or m.
        parts: the reward parts by name (:data:`REWARD_PARTS`), ``reward_ctrl`` already weighted.
    """

    reward: float
    success: bool
    joint_error: float
    parts: dict[str, float]


@dataclass(frozen=True)
class ObservationField:
    """One entry of the ``state`` observation.

    Attributes:
        name: its name (the row of the environment docstring's observation table).
        size: number of values.
        unit: their unit(s).
    """

    name: str
    size: int
    unit: str


@dataclass(frozen=True)
class ObservationLayout:
    """The ``state`` observation's entries, in order.

    Attributes:
        fields: the entries.
    """

    fields: tuple[ObservationField, ...]

    @property
    def size(self) -> int:
        """Length D of the observation vector."""
        return sum(f.size for f in self.fields)

    @property
    def slices(self) -> dict[str, slice]:
        """Each entry's slice of the observation vector, by name."""
        out, i = {}, 0
        for f in self.fields:
            out[f.name] = slice(i, i + f.size)
            i += f.size
        return out

    def slice(self, name: str) -> slice:
        """One entry's slice of the observation vector.

        Raises:
            InvalidChoiceError: no entry of that name.
        """
        check_choice("observation entry", name, [f.name for f in self.fields])
        return self.slices[name]


def observation_layout(num_hand_joints: int, num_object_joints: int) -> ObservationLayout:
    """The ``state`` observation of a hand with ``nh`` joints and an object with ``J`` joints.

    Args:
        num_hand_joints: nh, the hand's joints (6 wrist + fingers).
        num_object_joints: J, the object's joints.
    """
    nh, J = int(num_hand_joints), int(num_object_joints)
    F = ObservationField
    return ObservationLayout(
        (
            F("hand qpos", nh, "m, rad"),
            F("hand qvel", nh, "m/s, rad/s"),
            F("wrist position", 3, "m"),
            F("wrist quaternion", 4, "-"),
            F("keypoints", 3 * NUM_KEYPOINTS, "m"),
            F("object q", J, "rad or m"),
            F("object qdot", J, "rad/s or m/s"),
            F("goal", J, "rad or m"),
            F("goal - q", J, "rad or m"),
            F("region position", 3, "m"),
            F("region quaternion", 4, "-"),
        )
    )


@dataclass(frozen=True)
class ManipulationTask:
    """One manipulation task on an articulated object.

    Attributes:
        kind: ``"open"`` or ``"close"``.
        joint: index of the joint to move.
        start: (J,) joint values at the start, rad or m.
        goal: (J,) goal joint values, rad or m (only ``goal[joint]`` differs from ``start``).
        tolerance: success tolerance on the moved joint, rad or m.
        instruction: a sentence that states the task.
        weights: the reward's weights.
    """

    kind: str
    joint: int
    start: np.ndarray
    goal: np.ndarray
    tolerance: float
    instruction: str
    weights: RewardWeights = field(default_factory=RewardWeights)
    # The moved joint's start and goal as floats (set from start and goal), read at every step.
    _start_j: float = field(init=False, repr=False, compare=False, default=0.0)
    _goal_j: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        start, goal = np.asarray(self.start), np.asarray(self.goal)
        if start.shape != goal.shape or start.ndim != 1:
            raise InvalidArgumentError(
                f"a task's start and goal must be (J,) arrays of one shape, got {start.shape} "
                f"and {goal.shape}"
            )
        check_choice("joint index", self.joint, list(range(len(start))))
        distance = abs(float(goal[self.joint]) - float(start[self.joint]))
        if not distance > self.tolerance:
            raise InvalidArgumentError(
                f"the {self.kind!r} task's goal {float(goal[self.joint]):.4g} for joint "
                f"{self.joint} is within its success tolerance {self.tolerance:.4g} of the start "
                f"{float(start[self.joint]):.4g}: it would succeed before the hand moves; give a "
                f"goal more than {self.tolerance:.4g} from the start"
            )
        if not isinstance(self.weights, RewardWeights):
            raise InvalidArgumentError(
                f"a task's weights must be RewardWeights, got {type(self.weights).__name__}"
            )
        object.__setattr__(self, "_start_j", float(start[self.joint]))
        object.__setattr__(self, "_goal_j", float(goal[self.joint]))

    @property
    def num_joints(self) -> int:
        """J, the object's joints."""
        return len(self.start)

    def observation_layout(self, num_hand_joints: int) -> ObservationLayout:
        """The ``state`` observation of this task with a hand of ``num_hand_joints`` joints."""
        return observation_layout(num_hand_joints, self.num_joints)

    def joint_error(self, joint_value: float) -> float:
        """Distance of the moved joint's value (rad or m) to its goal, rad or m."""
        return abs(float(joint_value) - self._goal_j)

    def is_success(self, joint_value: float) -> bool:
        """Whether the moved joint's value (rad or m) is within the tolerance of the goal."""
        return self.joint_error(joint_value) <= self.tolerance

    def get_reward(self, measurement: Measurement, action: np.ndarray) -> Evaluation:
        """The reward, its parts and success of a measured state after an action.

        Args:
            measurement: the state, measured after the step.
            action: (nu,) the action the step applied, clipped to [-1, 1], float64.

        Returns:
            The :class:`Evaluation`; its ``parts`` are those of :class:`RewardWeights`.
        """
        w = self.weights
        qj = measurement.joint_value
        start, goal = self._start_j, self._goal_j
        err = abs(qj - goal)
        success = err <= self.tolerance
        progress = min(1.0, max(-1.0, (qj - start) / (goal - start)))
        reach = 1.0 - math.tanh(w.reach_scale * measurement.reach_distance)
        contact = min(measurement.num_contacts, w.contact_cap) / float(w.contact_cap)
        succ = float(success)
        ctrl = -w.ctrl * float(action.dot(action))  # as action @ action (the same BLAS call)
        reward = (
            w.reach * reach + w.contact * contact + w.joint * progress + w.success * succ + ctrl
        )
        parts = {
            "reward_reach": reach,
            "reward_contact": contact,
            "reward_joint": progress,
            "reward_success": succ,
            "reward_ctrl": ctrl,
        }
        return Evaluation(reward, success, err, parts)

    @classmethod
    def make(
        cls,
        obj,
        kind: str = "open",
        target: float | None = None,
        joint: int = 0,
        weights: RewardWeights | Mapping[str, Any] | None = None,
    ):
        """Builds a task for an object.

        Args:
            obj: the articulated object.
            kind: ``"open"`` or ``"close"``.
            target: goal value of the moved joint (rad or m); default 70 % of the range for
                "open" and fully closed for "close".
            joint: index of the joint to move.
            weights: the reward's weights (or a dict of some of their fields); ``None``: the
                defaults.

        Raises:
            InvalidChoiceError: unknown ``kind`` or ``joint``.
            InvalidArgumentError: ``target`` outside the joint range, on the wrong side, or
                within the success tolerance of the start (the task would succeed at once); or
                invalid ``weights`` (:meth:`RewardWeights.coerce`).
        """
        w = RewardWeights.coerce(weights)
        check_choice("task", kind, TASKS)
        check_choice("joint index", joint, list(range(obj.num_joints)))
        lo, hi = (float(v) for v in obj.joint_ranges[joint])
        mid = lo + DEFAULT_OPEN_FRACTION * (hi - lo)
        start = np.asarray(obj.joint_ranges, dtype=np.float64)[:, 0].copy()  # all closed
        if target is not None:
            target = float(target)
            if not (lo <= target <= hi) or not math.isfinite(target):
                raise InvalidArgumentError(
                    f"target {target} for joint {joint} ({obj.joints[joint].name}) is outside "
                    f"its range [{lo:.4g}, {hi:.4g}]"
                )
        if kind == "open":
            goal_v = mid if target is None else target
            if goal_v <= lo:
                raise InvalidArgumentError(f"an 'open' target must exceed the closed value {lo}")
            start[joint] = lo
        else:
            goal_v = lo if target is None else target
            start[joint] = mid if target is None or target < mid else hi
            if goal_v >= start[joint]:
                raise InvalidArgumentError(
                    f"a 'close' target must be below the start value {start[joint]:.4g}"
                )
        goal = start.copy()
        goal[joint] = goal_v
        tol = SUCCESS_TOLERANCE[obj.joints[joint].type]  # an imported object may mix types
        if not abs(goal_v - start[joint]) > tol:
            side, bound = ("above", start[joint] + tol) if kind == "open" else (
                "below", start[joint] - tol)  # fmt: skip
            raise InvalidArgumentError(
                f"target {goal_v:.4g} for joint {joint} ({obj.joints[joint].name}) is within the "
                f"success tolerance {tol:.4g} of the {kind!r} task's start {start[joint]:.4g}: "
                f"the task would succeed before the hand moves; give a target {side} "
                f"{bound:.4g} (the joint's range is [{lo:.4g}, {hi:.4g}])"
            )
        return cls(kind, joint, start, goal, tol, instruction(obj, kind, joint, goal_v, lo), w)


def format_joint_value(joint_type: str, value: float) -> str:
    """A joint value in words: degrees for revolute joints, centimetres for prismatic ones."""
    if joint_type == "revolute":
        return f"{math.degrees(value):.0f} degrees"
    return f"{100.0 * value:.0f} centimetres"


def instruction(obj, kind: str, joint: int, goal: float, closed: float) -> str:
    """The task as a sentence, e.g. "Open the laptop's screen to 110 degrees."."""
    part = obj.parts[[p.name for p in obj.parts].index(obj.joints[joint].part)].noun
    owner = f"{obj.category}'" if obj.category.endswith("s") else f"{obj.category}'s"
    what = f"the {owner} {part}" if obj.category != "custom" else f"the {part}"
    if kind == "close" and goal <= closed:
        return f"Close {what} fully."
    verb = "Open" if kind == "open" else "Close"
    return f"{verb} {what} to {format_joint_value(obj.joints[joint].type, goal)}."
