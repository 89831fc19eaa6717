"""The lab TOML: which adapter plays each role, and its settings (docs/hardware.md).

Everything lives under one ``[lab]`` table so the file can sit beside (or inside) a run's
configuration without touching `ugw_slam.core.config`:

    [lab]
    acquisition = "nidaq"          # simulated | nidaq
    pose = "aruco"                 # simulated | aruco | bag
    robot = "manual"               # simulated | manual
    [lab.nidaq]   ...  NidaqSettings fields
    [lab.aruco]   ...  ArucoSettings fields (+ camera = 0 | "url", or images = [...])
    [lab.aruco.reference] / [lab.aruco.robot]   TagBundle fields
    [lab.bag]     ...  BagSettings fields
    [lab.manual]  ...  ManualSettings fields

The settings classes live in their adapter modules; this loader only needs the standard
library, so naming a section whose library is missing fails only when that adapter is opened.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ugw_slam.core.errors import ConfigError, UgwError

ROLES = {"acquisition": ("simulated", "nidaq"), "pose": ("simulated", "aruco", "bag"),
         "robot": ("simulated", "manual")}


@dataclass(frozen=True)
class LabSettings:
    """Adapter choice per role plus the raw tables of each adapter's settings."""

    acquisition: str = "simulated"
    pose: str = "simulated"
    robot: str = "simulated"
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for role, kinds in ROLES.items():
            if getattr(self, role) not in kinds:
                raise ConfigError(f"lab.{role}: must be one of {', '.join(kinds)}; "
                                  f"got {getattr(self, role)!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "lab") -> LabSettings:
        lab = data.get("lab", {})
        if not isinstance(lab, dict):
            raise ConfigError(f"{source}: [lab] must be a table")
        roles = {k: v for k, v in lab.items() if k in ROLES}
        tables = {k: v for k, v in lab.items() if k not in ROLES}
        for name, table in tables.items():
            if name not in ("nidaq", "aruco", "bag", "manual") or not isinstance(table, dict):
                raise ConfigError(f"{source}: lab.{name}: unknown key or not a table "
                                  "(known: acquisition, pose, robot, nidaq, aruco, bag, manual)")
        try:
            return cls(tables=tables, **roles)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> LabSettings:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read lab file ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data, str(path))

    def settings(self, name: str, cls: type, exclude: tuple[str, ...] = ()) -> Any:
        """Build the settings dataclass `cls` from the [lab.<name>] table (keys checked)."""
        table = {k: v for k, v in self.tables.get(name, {}).items() if k not in exclude}
        try:
            return build(cls, table, f"lab.{name}")
        except UgwError as exc:
            raise ConfigError(str(exc)) from None


def _convert(tp: Any, value: Any, where: str) -> Any:
    """TOML value → field type: nested dataclasses, tuples of tuples, plain scalars."""
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: must be a table")
        return build(tp, value, where)
    origin = typing.get_origin(tp)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(tp)
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        return tuple(_convert(inner if inner is not None else args[min(i, len(args) - 1)], v,
                              f"{where}[{i}]") for i, v in enumerate(value))
    return value


def build(cls: type, table: dict[str, Any], where: str) -> Any:
    """Instantiate settings dataclass `cls` from a TOML table; unknown keys raise ConfigError."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    for key in table:
        if key not in known:
            raise ConfigError(f"{where}.{key}: unknown key (known: {', '.join(sorted(known))})")
    kwargs = {k: _convert(hints[k], v, f"{where}.{k}") for k, v in table.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"{where}: {exc}") from None
