"""Validation of what a :class:`~haoi_envs.envs.manipulation_env.ManipulationEnv` is given.

The constructor's settings, each step's action and a hand configuration (a reset option, or the
configuration :meth:`~haoi_envs.envs.hand_tracking.HandTrackingMixin.actuator_targets` holds):
each check raises :class:`~haoi_envs.errors.InvalidArgumentError` (or its choice subclass) with a
message that names the expected shape or values, so a bad value never reaches the physics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from haoi_envs.envs.env_observation import OBS_MODES
from haoi_envs.errors import InvalidArgumentError, check_choice

RENDER_MODES = ("rgb_array", "human")
"""The environments' render modes (``None``: no rendering)."""


def check_settings(
    task: str, obs_mode: str, render_mode: str | None, frame_skip: Any, num_points: int
) -> None:
    """Checks the constructor's settings (the environment's Args).

    Args:
        task: ``"open"`` or ``"close"``.
        obs_mode: one of :data:`~haoi_envs.envs.env_observation.OBS_MODES`.
        render_mode: one of :data:`RENDER_MODES`, or ``None``.
        frame_skip: physics steps per environment step, a positive integer.
        num_points: points of the point cloud observation (checked with ``"state+points"``).

    Raises:
        InvalidChoiceError: ``task``, ``obs_mode`` or ``render_mode`` is not a valid choice.
        InvalidArgumentError: ``frame_skip`` or ``num_points`` is not positive.
    """
    check_choice("task", task, ("open", "close"))
    check_choice("obs_mode", obs_mode, OBS_MODES)
    if render_mode is not None:
        check_choice("render_mode", render_mode, RENDER_MODES)
    if not isinstance(frame_skip, int | np.integer) or frame_skip < 1:
        raise InvalidArgumentError(f"frame_skip must be a positive integer, got {frame_skip!r}")
    if obs_mode == "state+points" and num_points < 1:
        raise InvalidArgumentError(f"num_points must be positive, got {num_points}")


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """An action as a new float64 array, checked (not yet clipped).

    Args:
        action: the action, ``shape`` numbers (array-like).
        shape: the action space's shape, ``(6 + nf,)``.

    Returns:
        ``shape`` float64, a new array.

    Raises:
        InvalidArgumentError: not numbers, the wrong shape, or NaN/infinite entries.
    """
    try:
        a = np.array(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidArgumentError(
            f"action must be {shape} numbers in [-1, 1], got {type(action).__name__} ({e})"
        ) from None
    if a.shape != shape:
        raise InvalidArgumentError(f"action has shape {a.shape}, expected {shape}")
    if not math.isfinite(np.add.reduce(a)):  # a.sum(), without its Python wrapper
        bad = np.flatnonzero(~np.isfinite(a)).tolist()
        raise InvalidArgumentError(
            f"action contains NaN or infinite values at indices {bad}; they are never fed "
            "to the physics"
        )
    return a


def check_reset_hand_qpos(hand_qpos: Any, nh: int) -> np.ndarray:
    """The ``reset(options={"hand_qpos": q})`` joint positions as a float64 array, checked.

    Args:
        hand_qpos: ``(nh,)`` hand joint positions (wrist slides m, hinges rad), array-like.
        nh: the number of hand joints.

    Returns:
        ``(nh,)`` float64.

    Raises:
        InvalidArgumentError: not ``(nh,)`` finite numbers.
    """
    try:
        q = np.asarray(hand_qpos, dtype=np.float64)
    except (TypeError, ValueError):
        q = np.zeros(0)
    if q.shape != (nh,) or not np.isfinite(q).all():
        raise InvalidArgumentError(
            f"hand_qpos must be ({nh},) finite joint positions (m, rad), got {np.shape(hand_qpos)}"
        )
    return q
