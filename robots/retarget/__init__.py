"""Retargeting MANO-like hand keypoints to the floating ShadowHand with mink."""

from robots.retarget.config import INPUT_FRAMES, MODES, RetargetConfig
from robots.retarget.errors import RetargetInputError
from robots.retarget.result import RetargetResult
from robots.retarget.retargeter import FrameSolution, Retargeter

__all__ = [
    "INPUT_FRAMES",
    "MODES",
    "FrameSolution",
    "RetargetConfig",
    "RetargetInputError",
    "RetargetResult",
    "Retargeter",
]
