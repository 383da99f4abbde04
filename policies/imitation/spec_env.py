"""A Gymnasium env that restarts, at each reset, one of a set of demo episodes (for PPO)."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.demo_format import EpisodeSpec
from haoi_envs.errors import InvalidArgumentError


class SpecResetEnv(gym.Env):
    """Episodes restarted from randomly drawn :class:`~haoi_envs.demo_format.EpisodeSpec`.

    One underlying env is made per (env id, instance, variant, joint) and reused: a reset
    draws a spec, sets its start, goal and hand configuration (:func:`fmt.reset_to`) and the
    episode is truncated after the spec's ``max_steps``. Rewards, observations and ``success``
    are the underlying env's.

    Args:
        specs: the episodes to draw from (all of one observation size).
        seed: seed of the draws.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, specs: Sequence[EpisodeSpec], seed: int = 0):
        if not specs:
            raise InvalidArgumentError("SpecResetEnv needs at least one episode spec")
        self.specs = list(specs)
        self._envs: dict = {}
        self._rng = np.random.default_rng(seed)
        first = self._env_of(self.specs[0])
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self._env, self._spec, self._t = first, self.specs[0], 0

    def _env_of(self, spec: EpisodeSpec):
        k = spec.env_kwargs
        key = (spec.env_id, k.get("instance"), k.get("variant"), k.get("joint"))
        if key not in self._envs:
            self._envs[key] = fmt.make_env(spec.replace(max_steps=10**9))
        return self._envs[key]

    def reset(self, *, seed: int | None = None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._spec = self.specs[int(self._rng.integers(len(self.specs)))]
        self._env = self._env_of(self._spec)
        self._t = 0
        return fmt.reset_to(self._env, self._spec, seed=0)  # the demo's reset (its region)

    def step(self, action):
        obs, r, term, trunc, info = self._env.step(action)
        self._t += 1
        trunc = bool(trunc or (not term and self._t >= self._spec.max_steps))
        return obs, r, term, trunc, info

    def close(self):
        for e in self._envs.values():
            e.close()
        self._envs.clear()
