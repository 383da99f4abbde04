"""Errors of the imitation learners."""

from __future__ import annotations

from haoi_envs.errors import HaoiError


class ImitationError(HaoiError, ValueError):
    """A run directory, setting or demos set the imitation learners cannot use (the message
    names what was wrong and the valid choices)."""
