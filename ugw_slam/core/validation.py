"""Value checks of configuration dataclasses: declared types, ranges, choices, registered names.

A field declares its range with `_num`, a fixed set of values with `_choice`, or a name
that must be registered for a role with `_registered`; `validate` checks every field of a
dataclass against its type and this metadata and raises a one-line ConfigError naming
``where.key``. This module imports neither the configuration nor the registries: the names
of a role come from the `registered` callback given to `validate`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import sys
import tomllib
import types
import typing
from collections.abc import Callable, Collection, Mapping
from dataclasses import field
from pathlib import Path
from typing import Any

from ugw_slam.core.errors import ConfigError

#: role -> the names registered for it (`ugw_slam.core.registry`), for `_registered` fields;
#: None leaves the field unchecked
Registered = Callable[[str], Collection[str] | None]


def _num(default: float | None, lo: float | None = None, hi: float | None = None, *,
         lo_open: bool = False, hi_open: bool = False, doc: str = "") -> Any:
    """A numeric field with its admissible range [lo, hi] (open ends with lo_open/hi_open)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open,
                                            "hi_open": hi_open, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str = "") -> Any:
    """A string field that must be one of `choices`."""
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _registered(default: str, role: str, doc: str = "") -> Any:
    """A string field naming a component registered for `role` (checked by `validate`
    through its `registered` callback)."""
    return field(default=default, metadata={"role": role, "doc": doc})


def _short(value: Any, limit: int = 60) -> str:
    """repr of a value for a one-line message, cut to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _expected_types(annotation: Any) -> tuple[Any, ...]:
    """The types a value of `annotation` may have (the members of a union)."""
    if isinstance(annotation, str):
        annotation = eval(annotation, {"float": float, "int": int, "str": str, "bool": bool,
                                       "None": None})
    if annotation is None:
        return (type(None),)
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return tuple(type(None) if a is type(None) else a for a in typing.get_args(annotation))
    return (annotation,)


def _is_instance(value: Any, t: Any) -> bool:
    """Whether `value` fits type `t` (int for float; bool is no number; generics by origin)."""
    if t is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if t is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if t is Any:
        return True
    origin = typing.get_origin(t)
    if origin is typing.Literal:
        return value in typing.get_args(t)
    if origin in (tuple, list):          # TOML gives arrays as lists
        return isinstance(value, tuple | list)
    if isinstance(origin, type):
        return isinstance(value, origin)
    return isinstance(value, t) if isinstance(t, type) else True


def _check_value(key: str, value: Any, expected: Any, meta: Any,
                 registered: Registered | None = None) -> None:
    """Raise ConfigError naming `key` unless `value` has an `expected` type and satisfies
    the field metadata `meta` (range, choices, registered role)."""
    expected = expected if isinstance(expected, tuple) else (expected,)
    if value is None:
        if type(None) in expected:
            return
        raise ConfigError(f"{key}: a value is required")
    if not any(_is_instance(value, t) for t in expected if t is not type(None)):
        names = "/".join("none" if t is type(None) else getattr(t, "__name__", str(t))
                         for t in expected)
        raise ConfigError(f"{key}: expected {names}, got {_short(value)} "
                          f"({type(value).__name__})")
    if isinstance(value, int | float) and not isinstance(value, bool):
        # Python ints are exact and unbounded: only a float can be NaN/inf, and an int given
        # for a float field must fit a float (TOML allows integers of any size).
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{key}: must be finite, got {value!r}")
        if isinstance(value, int) and int not in expected and abs(value) > sys.float_info.max:
            raise ConfigError(f"{key}: must be finite, got {_short(value)} (beyond float range)")
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
            op = ">" if meta.get("lo_open") else ">="
            raise ConfigError(f"{key}: must be {op} {lo:g}, got {_short(value)}")
        if hi is not None and (value > hi or (meta.get("hi_open") and value == hi)):
            op = "<" if meta.get("hi_open") else "<="
            raise ConfigError(f"{key}: must be {op} {hi:g}, got {_short(value)}")
    choices = meta.get("choices")
    role = meta.get("role")
    if choices is None and role is not None and registered is not None:
        names = registered(role)
        choices = None if names is None else tuple(names)
    if choices is not None and value not in choices:
        raise ConfigError(f"{key}: must be one of {', '.join(choices)}; got {_short(value)}")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """Resolved field annotations of a dataclass (unresolvable ones are left unchecked)."""
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):
        return {f.name: f.type for f in dataclasses.fields(cls) if not isinstance(f.type, str)}


def validate(section: Any, where: str, registered: Registered | None = None) -> None:
    """Check every field of the dataclass `section` against its type and metadata; errors
    name ``where.key``. `registered(role)` gives the admissible names of `_registered`
    fields (unchecked without it)."""
    hints = _hints(type(section))
    for f in dataclasses.fields(section):
        _check_value(f"{where}.{f.name}", getattr(section, f.name),
                     _expected_types(hints.get(f.name, Any)), f.metadata, registered)


def build_section(cls: type, data: Mapping[str, Any], source: str) -> Any:
    """The dataclass `cls` (a config section with a ``section`` name) from a TOML table;
    an unknown key or a bad value raises ConfigError naming ``source: section.key``."""
    known = {f.name for f in dataclasses.fields(cls)}
    retired: dict[str, str] = getattr(cls, "retired", {})
    for key in data:
        if key in retired:
            section = getattr(cls, "section", cls.__name__)
            raise ConfigError(f"{source}: {section}.{key}: no longer a key ({retired[key]})")
        if key not in known:
            close = difflib.get_close_matches(key, known, n=3)
            hint = (f"did you mean {' or '.join(close)}?" if close
                    else f"known: {', '.join(sorted(known))}")
            name = key if key.isidentifier() and len(key) <= 40 else _short(key, 40)
            section = getattr(cls, "section", cls.__name__)
            raise ConfigError(f"{source}: {section}.{name}: unknown key ({hint})")
    try:
        return cls(**data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def read_toml(path: str | Path, kind: str = "config file") -> dict[str, Any]:
    """The tables of a TOML file; any problem (unreadable, not UTF-8, not TOML) raises a
    one-line ConfigError naming the file."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a directory, or a FIFO that would block
        raise ConfigError(f"{path}: cannot read {kind} (not a regular file)")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {kind} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                          f"offset {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML (arrays or tables nested too deeply)") \
            from None
