"""Gymnasium environments of articulated-object manipulation.

The names below load on first use, so ``import haoi_envs`` (which registers the ids) stays light.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Embodiment": "haoi_envs.envs.embodiment",
    "HandNames": "haoi_envs.envs.embodiment",
    "ManipulationEnv": "haoi_envs.envs.manipulation_env",
    "ManipulationScene": "haoi_envs.envs.manipulation_scene",
    "ManipulationTask": "haoi_envs.envs.manipulation_task",
    "RewardWeights": "haoi_envs.envs.manipulation_task",
    "observation_layout": "haoi_envs.envs.manipulation_task",
    "articulated_id": "haoi_envs.envs.registration",
    "env_id": "haoi_envs.envs.registration",
    "register_all": "haoi_envs.envs.registration",
    "registered_ids": "haoi_envs.envs.registration",
}

__all__ = sorted(_EXPORTS)


_SUBMODULES = ("dm_env_view",)
"""Submodules reachable as attributes without importing them first (``envs.dm_env_view.load``)."""


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"haoi_envs.envs.{name}")
    raise AttributeError(f"module 'haoi_envs.envs' has no attribute {name!r}")
