"""Articulated-object manipulation with the MANO-like hand (``haoi_envs/<Category>-MANO-v0``)."""

from __future__ import annotations

from haoi_envs.envs.manipulation_env import ManipulationEnv
from haoi_envs.envs.mano_embodiment import ManoEmbodiment


class ManoManipulationEnv(ManipulationEnv):
    __doc__ = (
        "Open or close an articulated object with the open MANO-like hand.\n\n"
        "The hand has a 6-DoF actuated wrist and 21 anatomical finger hinges, so ``nh = 27`` and "
        "``nf = 21``: the action has 27 entries.\n\n" + (ManipulationEnv.__doc__ or "")
    )

    def __init__(self, category: str | None = "laptop", **kwargs):
        super().__init__(ManoEmbodiment(), category=category, **kwargs)
