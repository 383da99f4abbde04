"""Errors of the evaluator: bad inputs and unusable runs."""

from __future__ import annotations

from haoi_envs.errors import HaoiError
from policies.errors import ModelInputError, UnusableRunError


class EvaluatorError(HaoiError):
    """Root of the evaluator's errors."""


class EvaluatorInputError(EvaluatorError, ModelInputError):
    """A motion set, split, argument or pairing with a wrong shape, size or value.

    Args:
        what: the input that was wrong, e.g. ``"split"``.
        message: what was expected and what was given.
    """

    label = "evaluation input"


class EvaluatorCheckpointError(EvaluatorError, UnusableRunError):
    """An evaluator run that is missing, damaged, foreign, or trained on another dataset.

    Args:
        path: the checkpoint file or directory.
        reason: what was wrong with it.
    """

    model = "evaluator"
    command = "haoi train evaluator"
