"""The task of a manipulation episode: which joint, from where, to where, and its sentence."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from haoi_envs.constants import TASKS
from haoi_envs.errors import InvalidArgumentError, check_choice

DEFAULT_OPEN_FRACTION = 0.7
"""Goal of an "open" task (and start of a "close" task), as a fraction of the joint range."""

SUCCESS_TOLERANCE = {"revolute": math.radians(5.0), "prismatic": 0.02}
"""Distance to the goal (rad or m) within which the task counts as done."""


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
    """

    kind: str
    joint: int
    start: np.ndarray
    goal: np.ndarray
    tolerance: float
    instruction: str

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

    @classmethod
    def make(cls, obj, kind: str = "open", target: float | None = None, joint: int = 0):
        """Builds a task for an object.

        Args:
            obj: the articulated object.
            kind: ``"open"`` or ``"close"``.
            target: goal value of the moved joint (rad or m); default 70 % of the range for
                "open" and fully closed for "close".
            joint: index of the joint to move.

        Raises:
            InvalidChoiceError: unknown ``kind`` or ``joint``.
            InvalidArgumentError: ``target`` outside the joint range, on the wrong side, or
                within the success tolerance of the start (the task would succeed at once).
        """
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
        return cls(kind, joint, start, goal, tol, instruction(obj, kind, joint, goal_v, lo))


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
