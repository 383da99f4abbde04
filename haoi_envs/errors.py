"""The project's one root exception and its helpers.

Every error haoi raises on purpose derives from :class:`HaoiError`. Errors about a choice among
named values (a category, an instance, a task, a frame name) list the valid values and suggest the
nearest one, like Gymnasium's "Did you mean".
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class HaoiError(Exception):
    """Root of every error raised by haoi."""

    exit_code: int = 2
    """Exit status of the ``haoi`` command when this error ends it."""


class InvalidChoiceError(HaoiError, ValueError):
    """A value that is not one of the valid choices.

    Args:
        what: what the value names, e.g. ``"category"``.
        value: the value that was given.
        choices: the valid values.
    """

    def __init__(self, what: str, value: object, choices: Iterable[object]):
        self.what = what
        self.value = value
        self.choices = list(choices)
        msg = f"unknown {what} {value!r}; valid values: {format_choices(self.choices)}"
        hint = nearest(value, self.choices)
        if hint is not None:
            msg += f". Did you mean {hint!r}?"
        super().__init__(msg)


class InvalidArgumentError(HaoiError, ValueError):
    """A value with the wrong shape, type, range or content."""


class SimulationError(HaoiError, RuntimeError):
    """The physics diverged or produced a non-finite state."""


class OutputPathError(InvalidArgumentError):
    """An output path that would replace an input or an existing file, or cannot be created."""


class RunInterruptedError(HaoiError):
    """A long run stopped by Ctrl-C; the message says what was kept and how to resume.

    The ``haoi`` command exits with status 130, like a shell's for SIGINT.
    """

    exit_code = 130


def format_choices(choices: Iterable[object], limit: int = 40) -> str:
    """Formats a list of choices for an error message, eliding long lists."""
    items = [repr(c) for c in choices]
    if len(items) > limit:
        items = [*items[: limit // 2], "...", *items[-limit // 4 :]]
    return ", ".join(items)


def nearest(value: object, choices: Iterable[object]) -> object | None:
    """The choice closest to ``value`` by spelling (strings) or magnitude (integers), if any."""
    choices = list(choices)
    if isinstance(value, str):
        strs = [c for c in choices if isinstance(c, str)]
        lower = {c.lower(): c for c in strs}
        if value.lower() in lower:
            return lower[value.lower()]
        close = difflib.get_close_matches(value.lower(), list(lower), n=1, cutoff=0.5)
        return lower[close[0]] if close else None
    if isinstance(value, int) and not isinstance(value, bool):
        ints = [c for c in choices if isinstance(c, int) and not isinstance(c, bool)]
        if ints:
            return min(ints, key=lambda c: abs(c - value))
    return None


def check_choice(what: str, value: object, choices: Iterable[object]) -> None:
    """Raises :class:`InvalidChoiceError` unless ``value`` is one of ``choices``."""
    choices = list(choices)
    if value not in choices:
        raise InvalidChoiceError(what, value, choices)
