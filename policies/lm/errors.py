"""Errors of the manipulation language model: bad inputs and unusable runs."""

from __future__ import annotations

import os

from haoi_envs.errors import HaoiError, InvalidArgumentError


class LMError(HaoiError):
    """Root of the language model's errors."""


class LMInputError(LMError, InvalidArgumentError):
    """An instruction, context, prompt or argument with a wrong shape, type or value.

    Args:
        what: the input that was wrong, e.g. ``"context"``.
        message: what was expected and what was given.
    """

    def __init__(self, what: str, message: str):
        self.what = what
        super().__init__(f"language model input {what!r}: {message}")


class LMCheckpointError(LMError):
    """A language-model run that is missing, damaged, foreign, or built on another tokenizer.

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(
            f"cannot load language-model checkpoint {self.path!r}: {reason}; point at a run or "
            "checkpoint directory written by 'haoi train lm'"
        )
