"""Errors raised by the retargeter."""

from __future__ import annotations

from haoi_envs.errors import InvalidArgumentError


class RetargetInputError(InvalidArgumentError):
    """A retargeting input (array, file or saved result) with the wrong shape, keys or content."""
