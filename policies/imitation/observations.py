"""The two observation layouts the imitation learners handle, and the check that a policy and an
env agree on theirs.

A batch of observations is ``(N, D)`` float64 for the envs' ``obs_mode="state"`` (a flat
``Box``), or for ``obs_mode="state+points"`` (a ``Dict`` space) a dict of ``state`` (N, D)
float64, ``points`` (N, P, 3) and ``point_labels`` (N, P, 2) float32 (:data:`Observations`).
The functions here stack, join, index and convert both alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from haoi_envs.envs.env_observation import describe_obs_mode, observation_space, space_obs_mode
from policies.imitation.errors import ImitationError

Observations = np.ndarray | dict[str, np.ndarray]
"""A batch of observations: (N, D) values, or a dict of (N, ...) arrays per key."""
TensorObservations = torch.Tensor | dict[str, torch.Tensor]
"""A batch of observations as float32 tensors (what an SB3 policy's methods take)."""


def length(obs: Observations) -> int:
    """N, the observations in a batch."""
    if isinstance(obs, dict):
        return len(obs["state"])
    return len(obs)


def concat(parts: Sequence[Observations]) -> Observations:
    """Joins batches of one layout along the first axis (``np.concatenate`` for arrays)."""
    first = parts[0]
    if isinstance(first, dict):
        return {k: np.concatenate([_as_dict(p)[k] for p in parts]) for k in first}
    return np.concatenate(parts)  # type: ignore[arg-type]  # arrays, as the first


def head(obs: Observations) -> Observations:
    """An episode's (T + 1) observations without the last: the T the actions were chosen in."""
    if isinstance(obs, dict):
        return {k: v[:-1] for k, v in obs.items()}
    return obs[:-1]


def stack(rows: Sequence[Any], space: gym.Space) -> Observations:
    """Stacks single observations of an env (none: an empty batch of its space's shapes).

    Args:
        rows: observations as the env returns them.
        space: the env's observation space.

    Returns:
        (N, D) float64, or a dict of (N, ...) arrays of each key's dtype.
    """
    if isinstance(space, gym.spaces.Dict):
        return {
            k: np.asarray([r[k] for r in rows], s.dtype).reshape(-1, *(s.shape or ()))
            for k, s in space.spaces.items()
        }
    d = int(np.prod(space.shape or (0,)))
    return np.asarray(rows, np.float64).reshape(-1, d)


def to_tensor(obs: Observations) -> TensorObservations:
    """float32 tensors of a batch (per key for dict observations)."""
    if isinstance(obs, dict):
        return {k: torch.as_tensor(np.asarray(v), dtype=torch.float32) for k, v in obs.items()}
    return torch.as_tensor(np.asarray(obs), dtype=torch.float32)


def take(obs: TensorObservations, index: Any) -> TensorObservations:
    """Rows ``index`` of a batch of tensors (per key for dict observations)."""
    if isinstance(obs, dict):
        return {k: v[index] for k, v in obs.items()}
    return obs[index]


def single(obs: Any) -> TensorObservations:
    """A batch of one float32 observation, as an env returns it: (1, D) or a dict of (1, ...)."""
    if isinstance(obs, dict):
        return {k: torch.as_tensor(v, dtype=torch.float32)[None] for k, v in obs.items()}
    return torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1)


def to_torch(obs: Observations) -> torch.Tensor | dict[str, torch.Tensor]:
    """The arrays as tensors of their own dtype (for ``torch.save``)."""
    if isinstance(obs, dict):
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in obs.items()}
    return torch.from_numpy(obs)


def from_torch(obs: torch.Tensor | dict[str, torch.Tensor]) -> Observations:
    """The inverse of :func:`to_torch`."""
    if isinstance(obs, dict):
        return {k: v.numpy() for k, v in obs.items()}
    return obs.numpy()


def space_of(obs: Observations) -> gym.Space:
    """The env observation space of a batch: ``Box((D,), float64)``, or the ``Dict`` of
    ``obs_mode="state+points"`` with its points P."""
    if isinstance(obs, dict):
        return observation_space("state+points", obs["state"].shape[1], obs["points"].shape[1])
    return observation_space("state", obs.shape[1], 0)


def state_size(space: gym.Space) -> int:
    """D, the state's values in an observation space (the Box, or the Dict's ``state``)."""
    state = space["state"] if isinstance(space, gym.spaces.Dict) else space
    assert state.shape is not None, "the state is a Box"
    return int(np.prod(state.shape))


def describe(space: gym.Space) -> str:
    """The observation mode of a space, for messages: ``'state'`` or ``'state+points' (P
    points)``."""
    return describe_obs_mode(*space_obs_mode(space))


def check_same_mode(policy_space: gym.Space, env_space: gym.Space, where: str) -> None:
    """Refuses running a policy on an env of another observation mode (or point count).

    Args:
        policy_space: the policy's observation space.
        env_space: the env's.
        where: what the env is, for the message (e.g. its id).

    Raises:
        ImitationError: the modes differ (one line naming both).
    """
    if space_obs_mode(policy_space) != space_obs_mode(env_space):
        mode, n = space_obs_mode(policy_space)
        flags = f"--obs-mode {mode}" + (f" --num-points {n}" if n else "")
        raise ImitationError(
            f"the policy reads {describe(policy_space)} observations but {where} gives "
            f"{describe(env_space)} ones: use demos built with `haoi demos build {flags}` or a "
            "policy trained on demos of that mode"
        )


def _as_dict(obs: Observations) -> dict[str, np.ndarray]:
    if not isinstance(obs, dict):
        raise ImitationError("observations of 'state' and 'state+points' demos cannot be joined")
    return obs
