"""The default models shipped inside haoi: a tokenizer with its language model, and per-category
imitation policies for the ShadowHand, with the held-out sample that checks them.

>>> from policies.defaults import default_token_policy, default_imitation_policy
>>> policy = default_token_policy()                 # TokenPolicy of the shipped run
>>> shadow = default_imitation_policy("laptop")     # SB3 ActorCriticPolicy, or None

See :mod:`policies.defaults.store` for the layout, ``MODEL_CARD.md`` in the models folder for
what they are and how they score, and ``haoi models verify`` to check them.
"""

from __future__ import annotations

from policies.defaults.store import (
    MODELS_DIR,
    ShippedModelError,
    imitation_categories,
    imitation_run,
    lm_run,
    read_manifest,
)
from policies.defaults.verify import verify

__all__ = [
    "MODELS_DIR",
    "ShippedModelError",
    "default_imitation_policy",
    "default_token_policy",
    "imitation_categories",
    "imitation_run",
    "lm_run",
    "read_manifest",
    "verify",
]


def default_token_policy(device: str = "cpu", root=None):
    """The shipped tokenizer and language model as a :class:`~policies.lm.policy.TokenPolicy`."""
    from policies.lm.policy import TokenPolicy

    return TokenPolicy.load(lm_run(root), device=device)


def default_imitation_policy(category: str, root=None):
    """The shipped imitation policy of a category (an SB3 ``ActorCriticPolicy``), or ``None``."""
    from policies.imitation.checkpoint import load_policy

    run = imitation_run(category, root)
    return None if run is None else load_policy(run)[0]
