"""Errors of the hand-object tokenizer: bad inputs and unusable checkpoints."""

from __future__ import annotations

from haoi_envs.errors import HaoiError
from policies.errors import ModelInputError, UnusableRunError


class TokenizerError(HaoiError):
    """Root of the tokenizer's errors."""


class TokenizerInputError(TokenizerError, ModelInputError):
    """Frames, tokens or a batch with a missing key or a wrong shape, dtype or value.

    Args:
        what: the input that was wrong, e.g. ``"hand_pose"``.
        message: what was expected and what was given.
    """

    label = "tokenizer input"


class CheckpointError(TokenizerError, UnusableRunError):
    """A checkpoint that is missing, damaged, foreign or does not fit the configuration.

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    model = "tokenizer"
    command = "haoi train tokenizer"
