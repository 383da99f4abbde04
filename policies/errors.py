"""Error shapes shared by the trained models of ``policies`` (each model names its own classes)."""

from __future__ import annotations

import os

from haoi_envs.errors import HaoiError, InvalidArgumentError


class ModelInputError(InvalidArgumentError):
    """An input of a model with a missing key or a wrong shape, dtype or value.

    Subclasses set :attr:`label` (how the message names the input, e.g. ``"tokenizer input"``).

    Args:
        what: the input that was wrong, e.g. ``"hand_pose"``.
        message: what was expected and what was given.
    """

    label = "input"

    def __init__(self, what: str, message: str):
        self.what = what
        super().__init__(f"{self.label} {what!r}: {message}")


class UnusableRunError(HaoiError):
    """A checkpoint that is missing, damaged, foreign or does not fit.

    Subclasses set :attr:`model` (``"tokenizer"``) and :attr:`command` (what writes its runs).

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    model = "model"
    command = "haoi train"

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(
            f"cannot load {self.model} checkpoint {self.path!r}: {reason}; point at a run or "
            f"checkpoint directory written by '{self.command}'"
        )
