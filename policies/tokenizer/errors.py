"""Errors of the hand-object tokenizer: bad inputs and unusable checkpoints."""

from __future__ import annotations

import os

from haoi_envs.errors import HaoiError, InvalidArgumentError


class TokenizerError(HaoiError):
    """Root of the tokenizer's errors."""


class TokenizerInputError(TokenizerError, InvalidArgumentError):
    """Frames, tokens or a batch with a missing key or a wrong shape, dtype or value.

    Args:
        what: the input that was wrong, e.g. ``"hand_pose"``.
        message: what was expected and what was given.
    """

    def __init__(self, what: str, message: str):
        self.what = what
        super().__init__(f"tokenizer input {what!r}: {message}")


class CheckpointError(TokenizerError):
    """A checkpoint that is missing, damaged, foreign or does not fit the configuration.

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(
            f"cannot load tokenizer checkpoint {self.path!r}: {reason}; point at a run or "
            "checkpoint directory written by 'haoi train tokenizer'"
        )
