"""Registration of every haoi environment id with Gymnasium.

Ids are ``haoi_envs/<Category>-<Hand>-v0``: ``Laptop-MANO-v0`` ... ``Eyeglasses-MANO-v0`` for the
MANO-like hand and ``Laptop-Shadow-v0`` ... for the ShadowHand, plus the generic
``Articulated-MANO-v0`` and ``Articulated-Shadow-v0`` for an imported object, given by ``object=``
(a URDF or MJCF path, or an ``ArticulatedObject``). The ShadowHand environments live in the
``robots`` package and are registered here by a string entry point, so importing ``haoi_envs``
never imports ``robots``.
"""

from __future__ import annotations

import gymnasium as gym

from haoi_envs.constants import CATEGORIES

NAMESPACE = "haoi_envs"
MAX_EPISODE_STEPS = 200
HANDS = {
    "MANO": "haoi_envs.envs.mano_env:ManoManipulationEnv",
    "Shadow": "robots.envs.shadow_env:ShadowManipulationEnv",
}
ARTICULATED = "Articulated"
"""The name in the ids of an imported object's environments (``haoi_envs/Articulated-MANO-v0``)."""


def env_id(category: str, hand: str = "MANO", version: int = 0) -> str:
    """The Gymnasium id of a category's environment, e.g. ``haoi_envs/Laptop-MANO-v0``."""
    return f"{NAMESPACE}/{category.capitalize()}-{hand}-v{version}"


def articulated_id(hand: str = "MANO", version: int = 0) -> str:
    """The Gymnasium id of the imported-object environment of a hand, e.g.
    ``haoi_envs/Articulated-MANO-v0`` (it needs ``object=`` in ``gymnasium.make``)."""
    return f"{NAMESPACE}/{ARTICULATED}-{hand}-v{version}"


def registered_ids(hand: str | None = None, *, articulated: bool = False) -> list[str]:
    """All haoi ids (optionally of one hand) that are registered and whose package imports.

    Args:
        hand: ``"MANO"`` or ``"Shadow"``; ``None``: both.
        articulated: also list the ``Articulated-<Hand>-v0`` ids (after each hand's category
            ids), which need ``object=`` to make.
    """
    out: list[str] = []
    for h, entry in HANDS.items():
        if hand is not None and h != hand:
            continue
        if not _importable(entry):
            continue
        out.extend(env_id(c, h) for c in CATEGORIES)
        if articulated:
            out.append(articulated_id(h))
    return out


def _importable(entry: str) -> bool:
    import importlib.util

    mod = entry.split(":")[0]
    try:
        return importlib.util.find_spec(mod) is not None
    except ModuleNotFoundError:
        return False


def register_all() -> None:
    """Registers every id (idempotent)."""
    for hand, entry in HANDS.items():
        ids: dict[str, dict[str, str | None]] = {
            env_id(c, hand): {"category": c} for c in CATEGORIES
        }
        ids[articulated_id(hand)] = {"category": None}
        for i, kwargs in ids.items():
            if i in gym.registry:
                continue
            gym.register(
                id=i,
                entry_point=entry,
                kwargs=kwargs,
                max_episode_steps=MAX_EPISODE_STEPS,
            )
