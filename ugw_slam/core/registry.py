"""One registry per role: the components a configuration may name, filled by a decorator.

A role (strategy, backend, detector, grid, robot, acquisition, pose_source) keeps its
`Registry` in its home module (`ROLE_HOMES`), and a component joins it with
``@STRATEGIES.register("pathgain", params=...)``. Command-line choices, config validation and
the component's own TOML table ``[role.name]`` all read from it, so a new component is one
decorated class in one file; `register` does the same by role name, for scripts.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
from collections.abc import Callable, Collection, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from ugw_slam.core.errors import ConfigError
from ugw_slam.core.validation import _short, validate

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])

#: role -> module whose import registers the built-in components of that role
ROLE_HOMES: dict[str, str] = {
    "strategy": "explorer.planning",
    "backend": "ugw_slam.estimation",
    "detector": "ugw_slam.sensing.detectors",
    "grid": "ugw_slam.mapping.mapper",
    "robot": "explorer.sim.robot",
    "acquisition": "ugw_slam.io.adapters",
    "pose_source": "ugw_slam.io.adapters",
}

_REGISTRIES: dict[str, Registry[Any]] = {}


class RegistryUnavailable(RuntimeError):
    """A role's registry was asked for while its home module is still being imported."""


@dataclass(frozen=True)
class Component(Generic[T]):
    """A registered component: its name, what builds it, and its parameter dataclass (the
    keys of its ``[role.name]`` table; None when it takes none)."""

    name: str
    factory: Callable[..., T]
    params: type | None
    summary: str


class Registry(Generic[T]):
    """The components of one role, in registration order.

    `selector` is the configuration key that names one (e.g. ``explorer.strategy``); it
    starts every error message about an unknown name.
    """

    def __init__(self, role: str, selector: str) -> None:
        if role in _REGISTRIES:
            raise ValueError(f"a registry for role {role!r} exists already")
        self.role = role
        self.selector = selector
        self._components: dict[str, Component[T]] = {}
        _REGISTRIES[role] = self

    def register(self, name: str, *, params: type | None = None) -> Callable[[F], F]:
        """Class or function decorator: add the decorated factory under `name`."""
        if params is not None and not dataclasses.is_dataclass(params):
            raise TypeError(f"{self.role} {name!r}: params must be a dataclass")

        def add(factory: F) -> F:
            if name in self._components:
                raise ValueError(f"{self.role} {name!r} is registered already")
            doc = (factory.__doc__ or "").strip().splitlines()
            self._components[name] = Component(name, factory, params, doc[0] if doc else "")
            return factory

        return add

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._components)

    def __contains__(self, name: object) -> bool:
        return name in self._components

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._components))

    def __len__(self) -> int:
        return len(self._components)

    def get(self, name: str) -> Component[T]:
        """The component named `name`; ConfigError naming the selector key otherwise."""
        if name not in self._components:
            raise ConfigError(f"{self.selector}: unknown {self.role} {_short(name, 40)} "
                              f"(known: {', '.join(self._components)})")
        return self._components[name]

    def parameters(self, name: str, table: Mapping[str, Any] | None = None,
                   source: str | None = "config") -> Any:
        """The parameter object of `name` from its ``[role.name]`` table (defaults for the
        keys not given), type- and range-checked (`validate`); an unknown key or a bad value
        raises ConfigError naming ``source: role.name.key`` (no ``source:`` with None)."""
        params = self.get(name).params
        table = dict(table or {})
        where = f"{self.role}.{name}"
        prefix = "" if source is None else f"{source}: "
        if params is None:
            if table:
                key = next(iter(table))
                raise ConfigError(f"{prefix}{where}.{_key(key)}: unknown key "
                                  f"({self.role} {name!r} takes no parameters)")
            return None
        known = [f.name for f in dataclasses.fields(params) if f.init]
        for key in table:
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=3)
                hint = (f"did you mean {' or '.join(close)}?" if close
                        else f"known: {', '.join(known)}")
                raise ConfigError(f"{prefix}{where}.{_key(key)}: unknown key ({hint})")
        try:
            obj = params(**table)
            validate(obj, where)
        except ConfigError as exc:
            raise ConfigError(f"{prefix}{exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{prefix}{where}: {' '.join(str(exc).split())}") from None
        return obj


def _key(key: Any) -> str:
    """A table key for a message: as is when it is a short identifier, else its repr."""
    if isinstance(key, str) and key.isidentifier() and len(key) <= 40:
        return key
    return _short(key, 40)


def registered_names(role: str) -> tuple[str, ...] | None:
    """The names registered for `role`; None while its home module is still being imported
    (for `validation.validate`: a section built during that import is left unchecked)."""
    try:
        return registry(role).names()
    except RegistryUnavailable:
        return None


class FrozenTable(Mapping[str, Any]):
    """An immutable, hashable table: nested tables frozen too, arrays as tuples."""

    def __init__(self, data: Mapping[str, Any] | None = None) -> None:
        self._data = {k: freeze(v) for k, v in (data or {}).items()}

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and self._data == {k: freeze(v)
                                                             for k, v in other.items()}

    def __hash__(self) -> int:
        return hash(frozenset(self._data.items()))

    def __repr__(self) -> str:
        return repr(self._data)


def freeze(value: Any) -> Any:
    """`value` with tables as `FrozenTable` and arrays as tuples (hashable)."""
    if isinstance(value, FrozenTable):
        return value
    if isinstance(value, Mapping):
        return FrozenTable(value)
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """`value` with tables as dicts and arrays as lists (for TOML and for editing)."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [thaw(v) for v in value]
    return value


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def parameter_table(params: Any) -> dict[str, Any]:
    """The full ``[role.name]`` table of a parameter object: every key with its value, None
    left out (TOML has no null); {} for a component without parameters."""
    if params is None:
        return {}
    return {f.name: _plain(getattr(params, f.name)) for f in dataclasses.fields(params)
            if f.init and getattr(params, f.name) is not None}


def _changed(params: Any) -> dict[str, Any]:
    """The keys of `params` whose value differs from the parameter class's default."""
    table = parameter_table(params)
    try:
        default = parameter_table(type(params)())
    except (TypeError, ValueError, ConfigError):   # a class without defaults for every key
        return table
    return {k: v for k, v in table.items() if k not in default or freeze(v) != freeze(default[k])}


def component_tables(raw: Mapping[str, Any] | None, roles: Collection[str]) -> FrozenTable:
    """Validated component tables, role -> name -> {key: value}, of the given `roles`.

    Every table is checked by `Registry.parameters`; only the keys that differ from the
    component's defaults are kept (a table of defaults disappears), so two configurations
    with the same effective parameters compare equal however their files spelled them.
    Errors are ConfigError naming ``role.name[.key]`` (one line, no source).
    """
    out: dict[str, dict[str, Any]] = {}
    for role, named in (raw or {}).items():
        if role not in roles:
            raise ConfigError(f"{_key(role)}: not a role with component tables "
                              f"(known: {', '.join(roles)})")
        if not isinstance(named, Mapping):
            raise ConfigError(f"{role}: must be a table of [{role}.<name>] tables, "
                              f"got {_short(named, 40)}")
        reg = registry(role)
        for name, table in named.items():
            if name not in reg:
                raise ConfigError(f"{role}.{_key(name)}: unknown {role} "
                                  f"(known: {', '.join(reg.names())})")
            if not isinstance(table, Mapping):
                raise ConfigError(f"{role}.{name}: must be a [{role}.{name}] table, "
                                  f"got {_short(table, 40)}")
            changed = _changed(reg.parameters(name, table, source=None))
            if changed:
                out.setdefault(role, {})[name] = changed
    return FrozenTable(out)


def registry(role: str) -> Registry[Any]:
    """The registry of `role`, with the built-in components of its home module loaded."""
    if role not in ROLE_HOMES:
        raise ConfigError(f"unknown role {role!r} (known: {', '.join(ROLE_HOMES)})")
    if role not in _REGISTRIES:
        importlib.import_module(ROLE_HOMES[role])
    if role not in _REGISTRIES:  # the home module is still being imported (an import cycle)
        raise RegistryUnavailable(f"{ROLE_HOMES[role]} did not create the {role} registry "
                                  "(asked for while it is being imported?)")
    return _REGISTRIES[role]


def register(role: str, name: str, *, params: type | None = None) -> Callable[[F], F]:
    """Class or function decorator: add a component to the registry of `role` (strategy,
    backend, detector, grid, robot, acquisition, pose_source) under `name`, e.g.
    ``@register("strategy", "mine", params=MineParams)``; `params` is the dataclass of its
    ``[role.name]`` table (`Registry.register`)."""
    return registry(role).register(name, params=params)
