"""One way for every frozen configuration dataclass to validate itself and go to and from JSON.

Subclass :class:`JsonConfig` (with ``@dataclass(frozen=True)``) and get:

- ``to_dict()`` (JSON values: tuples become lists) and ``to_json()`` (a string, sorted keys);
- ``from_dict(d)`` / ``from_json(text)`` / ``load(path)``: unknown keys refused with the valid ones
  listed and the nearest suggested, JSON lists turned back into the tuples the fields declare;
- ``save(path)``: written atomically.

Errors are raised through :meth:`JsonConfig.config_error`, which a package overrides to raise its
own error class. :func:`check_int` and :func:`check_float` are the one place that validates
numbers (booleans are never integers).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from haoi_envs.errors import InvalidArgumentError, nearest

C = TypeVar("C", bound="JsonConfig")


def check_int(
    name: str,
    value: Any,
    lo: int | None = None,
    hi: int | None = None,
    error: Callable[[str, str], Exception] | None = None,
) -> None:
    """Refuses anything but an integer in ``[lo, hi]`` (``True``/``False`` are refused too).

    Args:
        name: the field, for the message.
        value: the value.
        lo: the least allowed value (``None``: no bound).
        hi: the largest allowed value (``None``: no bound).
        error: ``error(name, message)`` builds the exception (default
            :class:`~haoi_envs.errors.InvalidArgumentError`).
    """
    ok = isinstance(value, int) and not isinstance(value, bool)
    ok = ok and (lo is None or value >= lo) and (hi is None or value <= hi)
    if not ok:
        bounds = " and ".join(
            s
            for s in (f">= {lo}" if lo is not None else "", f"<= {hi}" if hi is not None else "")
            if s
        )
        msg = f"must be an integer{' ' + bounds if bounds else ''}, got {value!r}"
        raise (error or _default_error)(name, msg)


def check_float(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    open_lo: bool = False,
    error: Callable[[str, str], Exception] | None = None,
) -> None:
    """Refuses anything but a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > lo if open_lo else value >= lo) and value <= hi
    if not ok:
        side = ">" if open_lo else ">="
        msg = f"must be a finite number {side} {lo} and <= {hi}, got {value!r}"
        raise (error or _default_error)(name, msg)


def field_default(cls: type, name: str) -> Any:
    """The default of a dataclass field (what a command's flag defaults to, so the literal lives
    in one place).

    Raises:
        InvalidChoiceError: no such field (the valid ones listed).
    """
    from haoi_envs.errors import check_choice

    found = {f.name: f for f in dataclasses.fields(cls)}
    check_choice(f"field of {cls.__name__}", name, list(found))
    f = found[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise InvalidArgumentError(f"{cls.__name__}.{name} has no default")


def _default_error(what: str, message: str) -> Exception:
    return InvalidArgumentError(f"{what} {message}")


def _tuple_fields(cls: type) -> set[str]:
    """Fields declared as tuples (``tuple[...]`` or ``tuple[...] | None``)."""
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # unresolvable annotations: fall back to their text
        return {f.name for f in dataclasses.fields(cls) if "tuple" in str(f.type)}
    out = set()
    for f in dataclasses.fields(cls):
        t = hints.get(f.name)
        args = typing.get_args(t) if typing.get_origin(t) is not tuple else (t,)
        if typing.get_origin(t) is tuple or any(typing.get_origin(a) is tuple for a in args):
            out.add(f.name)
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


class JsonConfig:
    """JSON round trip and validation hooks of a frozen configuration dataclass."""

    @classmethod
    def config_error(cls, what: str, message: str) -> Exception:
        """The exception for a bad key or value (override to raise the package's own)."""
        return _default_error(what, message)

    @classmethod
    def legacy_defaults(cls) -> dict[str, Any]:
        """Values of fields that older files lack (they predate the field), applied before the
        file's own."""
        return {}

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON values (tuples become lists)."""
        return {
            f.name: _jsonable(getattr(self, f.name))
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
        }

    def to_json(self) -> str:
        """The configuration as a JSON object (sorted keys)."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls: type[C], d: Mapping[str, Any]) -> C:
        """Rebuilds a configuration, refusing unknown keys.

        Raises:
            the class's :meth:`config_error`: not a mapping, unknown keys or invalid values.
        """
        if not isinstance(d, Mapping):
            raise cls.config_error("config", f"must be a JSON object, got {type(d).__name__}")
        known = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        extra = sorted(set(d) - set(known))
        if extra:
            hint = nearest(extra[0], known)
            more = f". Did you mean {hint!r}?" if hint is not None else ""
            raise cls.config_error("config", f"unknown keys {extra}; valid: {sorted(known)}{more}")
        tuples = _tuple_fields(cls)
        values = {**cls.legacy_defaults(), **d}
        values = {
            k: tuple(v) if k in tuples and isinstance(v, list) else v for k, v in values.items()
        }
        try:
            return cls(**values)
        except TypeError as e:  # a required field missing
            raise cls.config_error("config", str(e)) from None

    @classmethod
    def from_json(cls: type[C], text: str) -> C:
        """Parses :meth:`to_json` output.

        Raises:
            the class's :meth:`config_error`: not JSON, unknown keys or invalid values.
        """
        try:
            d = json.loads(text)
        except ValueError as e:
            raise cls.config_error("config", f"is not valid JSON ({e})") from None
        return cls.from_dict(d)

    @classmethod
    def load(cls: type[C], path: str | os.PathLike) -> C:
        """Reads a configuration file.

        Raises:
            the class's :meth:`config_error`: no such file, or a bad one.
        """
        p = Path(path)
        if not p.is_file():
            raise cls.config_error("config", f"no file {os.fspath(p)!r}")
        return cls.from_json(p.read_text())

    def save(self, path: str | os.PathLike) -> str:
        """Writes :meth:`to_json` atomically; returns the path."""
        from haoi_envs.atomic import atomic_write_text

        return atomic_write_text(path, self.to_json() + "\n")
