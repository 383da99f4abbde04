"""Errors of the manipulation language model: bad inputs and unusable runs."""

from __future__ import annotations

from haoi_envs.errors import HaoiError
from policies.errors import ModelInputError, UnusableRunError


class LMError(HaoiError):
    """Root of the language model's errors."""


class LMInputError(LMError, ModelInputError):
    """An instruction, context, prompt or argument with a wrong shape, type or value.

    Args:
        what: the input that was wrong, e.g. ``"context"``.
        message: what was expected and what was given.
    """

    label = "language model input"


class LMCheckpointError(LMError, UnusableRunError):
    """A language-model run that is missing, damaged, foreign, or built on another tokenizer.

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    model = "language-model"
    command = "haoi train lm"
