"""The ``haoi`` entry point: assembles the subcommands that each package contributes.

Packages contribute subcommands through the ``haoi.commands`` entry-point group (see
``pyproject.toml``): each entry is a function ``register(subparsers)`` that adds its parsers and
sets ``func`` on each to a callable ``func(args) -> int``. This is the one place where
``haoi_envs``, ``policies`` and ``robots`` meet, and it imports none of them directly.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import entry_points

from haoi_envs.errors import HaoiError, RunInterruptedError

GROUP = "haoi.commands"


def build_parser() -> argparse.ArgumentParser:
    """The parser with every installed package's subcommands."""
    parser = argparse.ArgumentParser(
        prog="haoi", description="Language-guided hand manipulation of articulated objects."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        try:
            register = ep.load()
        except ImportError as e:  # a package of the distribution that is not importable
            print(f"haoi: skipping subcommand {ep.name!r}: {e}", file=sys.stderr)
            continue
        register(sub)
    return parser


LOGGERS = ("haoi_envs", "policies", "robots")
"""The packages' loggers, whose records the command prints to stderr."""


class _Formatter(logging.Formatter):
    """``message`` for info, ``warning: message`` (``error: ...``) above."""

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        return text if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {text}"


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a record comes (tests swap it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def configure_logging(level: int = logging.INFO) -> None:
    """Sends the packages' log records of ``level`` and above to stderr (once per process).

    Library code logs (``logging.getLogger(__name__)``) and never prints; the command decides what
    to show.
    """
    for name in LOGGERS:
        lg = logging.getLogger(name)
        lg.setLevel(level)
        if not any(isinstance(h, _StderrHandler) for h in lg.handlers):
            h = _StderrHandler()
            h.setFormatter(_Formatter("%(message)s"))
            lg.addHandler(h)


def main(argv: list[str] | None = None) -> int:
    """Runs the ``haoi`` command; returns the exit code."""
    configure_logging()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RunInterruptedError as e:
        print(f"haoi {args.command}: interrupted: {e}", file=sys.stderr)
        return e.exit_code
    except HaoiError as e:
        print(f"haoi {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print(f"haoi {args.command}: interrupted", file=sys.stderr)
        return RunInterruptedError.exit_code


if __name__ == "__main__":
    sys.exit(main())
