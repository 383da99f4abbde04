"""The ``info`` dicts of an environment's ``reset`` and ``step``.

Keys: ``success``, ``instruction`` (a sentence that states the task), ``joint_error`` (the moved
joint's distance to its goal, rad or m), ``num_contacts`` (hand contacts with the moved part),
``diverged`` (the step diverged and the episode is truncated), and after a step the reward parts
(:data:`~haoi_envs.envs.manipulation_task.REWARD_PARTS`).
"""

from __future__ import annotations

from typing import Any

from haoi_envs.envs.manipulation_task import Evaluation, ManipulationTask, Measurement


def reset_info(task: ManipulationTask) -> dict[str, Any]:
    """The info of a reset: no success, error or contacts yet, not diverged."""
    return {"success": False, "instruction": task.instruction, "joint_error": 0.0,
            "num_contacts": 0, "diverged": False}  # fmt: skip


def step_info(
    task: ManipulationTask, meas: Measurement, ev: Evaluation, diverged: bool
) -> dict[str, Any]:
    """The info of a step.

    Args:
        task: the task (its instruction).
        meas: what was read of the simulation after the step.
        ev: the task's evaluation of it (success, joint error, reward parts).
        diverged: whether the step diverged.
    """
    info = {
        "success": ev.success,
        "instruction": task.instruction,
        "joint_error": ev.joint_error,
        "num_contacts": meas.num_contacts,
        "diverged": diverged,
    }
    info.update(ev.parts)
    return info
