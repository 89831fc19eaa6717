"""One typed configuration object for the whole pipeline.

Defaults are the simulation column of Table 3.1 of the thesis (β=0.2, α=0.7, δ=0.2,
s_exp=20 cm, ρ=15 cm, σ=2 cm, 10×10 mm cells, prominence percentile 80 %) and the
1700×1000×6 mm steel plate with a 2-cycle 100 kHz burst sampled at 1.25 MHz.

Every section is a frozen dataclass (`ugw_slam.core.sections`, re-exported here); each field
declares its admissible range or choices in its metadata, and `validate` checks them with
messages that name ``section.key``.
`Config.from_toml` (or `load_config`, with overrides) rejects unknown keys; `Config.to_toml`
writes a file that loads back to an equal object, so a result can always be repeated from
the `config.toml` beside it. A table ``[role.name]`` holds the parameters of a registered
component (`Config.component`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from ugw_slam.core.errors import ConfigError
from ugw_slam.core.registry import (
    FrozenTable,
    component_tables,
    parameter_table,
    registered_names,
    registry,
    thaw,
)
from ugw_slam.core.sections import (
    BackendConfig,
    ExplorerConfig,
    MappingConfig,
    MaterialConfig,
    PlateConfig,
    PropagationConfig,
    RobotConfig,
    SensingConfig,
    SignalConfig,
    SimulationConfig,
)
from ugw_slam.core.validation import _check_value, _short, build_section, read_toml, validate

__all__ = ["ROLES", "SEED_MAX", "BackendConfig", "Config", "ExplorerConfig", "MappingConfig",
           "MaterialConfig", "PlateConfig", "PropagationConfig", "RobotConfig", "SensingConfig",
           "SignalConfig", "SimulationConfig", "load_config"]


def _section_class(f: dataclasses.Field[Any]) -> type[Any]:
    """The section dataclass of a `Config` field: the class its default factory is."""
    cls = f.default_factory
    if not isinstance(cls, type):
        raise TypeError(f"Config.{f.name}: not a section (its default factory is no class)")
    return cls


@dataclass(frozen=True)
class Config:
    """The resolved configuration of one run. `components`: the ``[role.name]`` tables, role
    -> name -> the keys that differ from the defaults (`registry.component_tables`); an
    InitVar, so ``dataclasses.fields(Config)`` stays the sections and the seed."""

    material: MaterialConfig = field(default_factory=MaterialConfig)
    plate: PlateConfig = field(default_factory=PlateConfig)
    signal: SignalConfig = field(default_factory=SignalConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    propagation: PropagationConfig = field(default_factory=PropagationConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    seed: int = 0
    components: InitVar[Mapping[str, Mapping[str, Mapping[str, Any]]] | None] = None

    def __post_init__(self, components: Mapping[str, Any] | None) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "seed":
                continue
            if not isinstance(value, _section_class(f)):
                raise ConfigError(f"{f.name}: must be a [{f.name}] section, got {_short(value)}")
            validate(value, f.name, registered_names)
        _check_value("seed", self.seed, int, {"lo": 0, "hi": SEED_MAX})
        s = self.sensing
        if s.crosstalk_window_start > s.crosstalk_window_end:
            raise ConfigError(f"sensing.crosstalk_window_start: must be <= crosstalk_window_end "
                              f"({s.crosstalk_window_end:g} s), got {s.crosstalk_window_start:g}")
        object.__setattr__(self, "components", component_tables(components, ROLES))

    def _tables(self) -> FrozenTable:
        """The component tables, role -> name -> changed keys (the ``components`` InitVar
        as `__post_init__` resolved it; type checkers see an InitVar as no attribute)."""
        tables: FrozenTable = self.__dict__["components"]
        return tables

    def _identity(self) -> tuple[Any, ...]:
        return (*(getattr(self, f.name) for f in dataclasses.fields(self)), self._tables())

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        return self._identity() == other._identity()

    def __hash__(self) -> int:
        return hash(self._identity())

    def component(self, role: str, name: str | None = None) -> Any:
        """The parameter object of component `name` of `role` (default: the selected one, e.g.
        explorer.strategy), defaults for the keys not in its table; None without parameters."""
        if name is None:
            if role not in ROLES:
                raise ConfigError(f"{role}: not a role the configuration selects "
                                  f"(known: {', '.join(ROLES)})")
            sec, key = ROLES[role]
            name = getattr(getattr(self, sec), key)
        table = self._tables().get(role, {}).get(name)
        return registry(role).parameters(name, table, source=None)

    def component_tables(self) -> dict[str, dict[str, dict[str, Any]]]:
        """role -> name -> the full parameter table (every key, its effective value) of the
        component each role selects and of every component with a table: what `to_dict`
        writes, so that a result's config.toml repeats the run exactly."""
        out: dict[str, dict[str, dict[str, Any]]] = {}
        for role, (sec, key) in ROLES.items():
            given = self._tables().get(role, {})
            for name in dict.fromkeys([getattr(getattr(self, sec), key), *given]):
                table = parameter_table(self.component(role, name))
                if table:
                    out.setdefault(role, {})[name] = table
        return out

    # -- TOML -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> Config:
        """Build from nested tables; unknown sections or keys raise ConfigError. A dict under
        a role (top level, or inside the role's section) is a component table."""
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: expected a table of sections")
        kwargs: dict[str, Any] = {}
        tables: dict[str, Any] = {}
        sections = {f.name: f for f in dataclasses.fields(cls)}
        for name, value in data.items():
            if name in ROLES and name not in sections:
                tables[name] = value
                continue
            if name not in sections:
                raise ConfigError(f"{source}: unknown section or key {_short(name)} "
                                  f"(known: {', '.join(_KNOWN)})")
            if name == "seed":
                kwargs[name] = value
                continue
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: [{name}] must be a table, got {_short(value)}")
            section_cls = _section_class(sections[name])
            if name in ROLES:
                keys = {f.name for f in dataclasses.fields(section_cls)}
                named = {k: v for k, v in value.items() if isinstance(v, dict) and k not in keys}
                if named:
                    tables[name] = named
                    value = {k: v for k, v in value.items() if k not in named}
            kwargs[name] = build_section(section_cls, value, source)
        try:
            return cls(**kwargs, components=tables)
        except (ConfigError, TypeError) as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Config:
        """Load a TOML file; any problem (unreadable, not UTF-8, not TOML, unknown key, bad
        value) raises ConfigError naming the file and the key."""
        return cls.from_dict(read_toml(path, "config file"), str(path))

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict with the component tables (`component_tables`); None values are
        left out (TOML has no null)."""
        out: dict[str, Any] = {"seed": self.seed}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value) and not isinstance(value, type):
                out[f.name] = {k: v for k, v in dataclasses.asdict(value).items()
                               if v is not None}
        for role, named in self.component_tables().items():
            out.setdefault(role, {}).update(named)
        return out

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def write(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml(), encoding="utf-8")

    def replace(self, **sections: Any) -> Config:
        """Copy with whole sections or dotted overrides, e.g. replace(**{"explorer.alpha": 0.5});
        ``role.name.key`` sets one key of a component table (``strategy.pathgain.top_k``),
        ``role.name`` a whole table, ``components`` all of them."""
        kwargs: dict[str, Any] = {}
        tables: dict[str, Any] = thaw(self._tables())
        for key, value in sections.items():
            sec, _, name = key.partition(".")
            if key == "components":
                tables = thaw(value) if value is not None else {}
                continue
            if sec in ROLES and _names_component(sec, name, value):
                comp, _, param = name.partition(".")
                if not comp:
                    tables[sec] = thaw(value)
                elif param:
                    tables.setdefault(sec, {}).setdefault(comp, {})[param] = value
                elif isinstance(value, Mapping):
                    tables.setdefault(sec, {})[comp] = thaw(value)
                else:
                    raise ConfigError(f"{key}: must be a [{key}] table, got {_short(value)}")
                continue
            if sec not in _SECTIONS:
                raise ConfigError(f"unknown section or key {key!r} (known: {', '.join(_KNOWN)})")
            if name:
                base = kwargs.get(sec, getattr(self, sec))
                if sec == "seed" or name not in {f.name for f in dataclasses.fields(base)}:
                    raise ConfigError(f"unknown key {key!r}")
                kwargs[sec] = dataclasses.replace(base, **{name: value})
            else:
                kwargs[key] = value
        return dataclasses.replace(self, **kwargs, components=tables)


#: Section and top-level key names of `Config`, and the largest seed (TOML's integer range).
_FIELDS = {f.name: f for f in dataclasses.fields(Config)}
_SECTIONS = tuple(_FIELDS)
SEED_MAX = 2**63 - 1
#: role -> (section, key) of the field naming its component: the roles whose components
#: may have a table in the configuration (``[strategy.pathgain]``, ``[backend.<kind>]``)
ROLES: dict[str, tuple[str, str]] = {
    f.metadata["role"]: (s.name, f.name)
    for s in dataclasses.fields(Config) if s.name != "seed"
    for f in dataclasses.fields(_section_class(s))
    if "role" in f.metadata}
#: what may stand at the top level of a configuration file
_KNOWN = _SECTIONS + tuple(r for r in ROLES if r not in _SECTIONS)


def load_config(path: str | Path | None = None, **overrides: Any) -> Config:
    """The configuration of the TOML file at `path` (the defaults without one) with the
    overrides of `Config.replace`, e.g. ``load_config("my.toml", seed=3,
    **{"explorer.alpha": 0.6})``; any problem raises ConfigError naming the file or key."""
    config = Config.from_toml(path) if path is not None else Config()
    return config.replace(**overrides) if overrides else config


def _names_component(role: str, name: str, value: Any) -> bool:
    """Whether the override ``role.name[.key]`` is about a component table, not a section key."""
    if role not in _SECTIONS:
        return True
    first, dot, _ = name.partition(".")
    keys = {f.name for f in dataclasses.fields(_section_class(_FIELDS[role]))}
    return bool(first) and first not in keys and (bool(dot) or isinstance(value, Mapping))
