"""Gymnasium environments of articulated-object manipulation."""

from haoi_envs.envs.embodiment import Embodiment, HandNames
from haoi_envs.envs.manipulation_env import ManipulationEnv
from haoi_envs.envs.manipulation_scene import ManipulationScene
from haoi_envs.envs.manipulation_task import ManipulationTask
from haoi_envs.envs.registration import env_id, register_all, registered_ids

__all__ = [
    "Embodiment",
    "HandNames",
    "ManipulationEnv",
    "ManipulationScene",
    "ManipulationTask",
    "env_id",
    "register_all",
    "registered_ids",
]
