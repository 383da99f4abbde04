"""A dm_env view of the manipulation tasks, built with dm_control's ``control.Environment``.

For users of the dm_control stack: the same scenes, observations and rewards as the Gymnasium
environments, through the ``dm_env`` TimeStep API and a ``dm_control.mujoco.Physics``.

Example:
    >>> from haoi_envs.envs.dm_env_view import load
    >>> env = load("laptop")
    >>> ts = env.reset()
    >>> ts = env.step(np.zeros(env.action_spec().shape))
"""

from __future__ import annotations

import collections
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco.wrapper import core as dm_core
from dm_control.rl import control
from dm_env import specs

from haoi_envs.envs.registration import MAX_EPISODE_STEPS, env_id

if TYPE_CHECKING:
    from haoi_envs.envs.manipulation_env import ManipulationEnv


class HaoiTask(control.Task):
    """A dm_control Task that delegates to a haoi Gymnasium environment's logic.

    The Gymnasium environment's ``data`` is replaced by the Physics' data, so both views step the
    same simulation state.

    Args:
        env: an unwrapped :class:`~haoi_envs.envs.manipulation_env.ManipulationEnv`.
        seed: seed of the episode sequence.
    """

    def __init__(self, env: ManipulationEnv, seed: int | None = None):
        self._env = env
        self._seed = seed
        self._last: tuple[float, bool, dict[str, Any]] = (0.0, False, {})
        self._action = np.zeros(env.action_space.shape)

    def initialize_episode(self, physics) -> None:
        env = self._env
        env.data = physics.data.ptr
        env.reset(seed=self._seed)
        self._seed = None  # later episodes continue the seeded generator
        physics.forward()

    def before_step(self, action, physics) -> None:
        self._action = self._env.apply_action(action)

    def after_step(self, physics) -> None:
        self._last = self._env.evaluate(self._action)

    def action_spec(self, physics) -> specs.BoundedArray:
        sp = self._env.action_space
        return specs.BoundedArray(sp.shape, np.float64, sp.low, sp.high, name="action")

    def get_observation(self, physics) -> collections.OrderedDict:
        obs = self._env.observation()
        if isinstance(obs, dict):
            return collections.OrderedDict(obs)
        return collections.OrderedDict(state=obs)

    def get_reward(self, physics) -> float:
        return float(self._last[0])

    def get_termination(self, physics):
        success = self._last[1]
        return 0.0 if success and self._env.terminate_on_success else None

    @property
    def info(self) -> dict:
        """The info dictionary of the last step (reward parts, success, instruction)."""
        return self._last[2]


def load(
    category: str, hand: str = "MANO", seed: int | None = None, **kwargs
) -> control.Environment:
    """A dm_env environment of a category's manipulation task.

    Args:
        category: object category.
        hand: ``"MANO"`` (or ``"Shadow"`` when the robots package is installed).
        seed: episode seed.
        **kwargs: the Gymnasium environment's keyword arguments (instance, task, target, ...).

    Returns:
        A ``dm_control.rl.control.Environment`` (a ``dm_env.Environment``).
    """
    # what every haoi id registers
    env = cast("ManipulationEnv", gym.make(env_id(category, hand), **kwargs).unwrapped)
    if env.instance is None:
        from haoi_envs.errors import InvalidArgumentError

        raise InvalidArgumentError(
            "the dm_env view needs a fixed instance (an index), not instance=None"
        )
    physics = dm_mujoco.Physics.from_model(dm_core.MjModel(env.model))
    # dm_control's default stepping (mj_step2 ... mj_step1) is the Gymnasium environment's too.
    task = HaoiTask(env, seed=seed)
    dt = env.model.opt.timestep * env.frame_skip
    return control.Environment(
        physics,
        task,
        time_limit=MAX_EPISODE_STEPS * dt,
        n_sub_steps=env.frame_skip,
    )
