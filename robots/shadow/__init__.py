"""The floating ShadowHand model: MJCF from gymnasium-robotics, keypoint sites, scene building."""

from robots.shadow.model import (
    DEFAULT_PREFIX,
    build_shadow_model,
    build_shadow_scene,
    build_shadow_spec,
    shadow_element,
    shadow_names,
    shadow_spec,
)
from robots.shadow.names import ShadowNames

__all__ = [
    "DEFAULT_PREFIX",
    "ShadowNames",
    "build_shadow_model",
    "build_shadow_scene",
    "build_shadow_spec",
    "shadow_element",
    "shadow_names",
    "shadow_spec",
]
