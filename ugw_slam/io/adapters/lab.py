"""The lab TOML: which adapter plays each role, and its settings (docs/hardware.md).

Everything lives under one ``[lab]`` table (`LabSettings` shows its layout) so the file can sit
beside (or inside) a run's configuration without touching `ugw_slam.core.config`. The
settings classes live in their adapter modules; this loader only needs the standard library,
so naming a section whose library is missing fails only when that adapter is opened.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ugw_slam.core.errors import ConfigError, UgwError
from ugw_slam.core.registry import registry

#: lab role -> the registry role whose names it may take (`ugw_slam.io.adapters.base`)
REGISTERED_ROLES = {"acquisition": "acquisition", "pose": "pose_source"}
#: the robots a lab file may name (the live loop builds them: twin or `manual.ManualRobot`)
ROBOTS = ("simulated", "manual")
#: the lab roles, in the order of the [lab] keys
ROLE_KEYS = ("acquisition", "pose", "robot")
#: the twins are built by the live loop and take no [lab.<name>] table
SIMULATED = "simulated"


def kinds(role: str) -> tuple[str, ...]:
    """The adapter names lab.<role> may take (acquisition, pose: from the registries)."""
    return ROBOTS if role == "robot" else registry(REGISTERED_ROLES[role]).names()


def table_names() -> tuple[str, ...]:
    """The adapters that may have a [lab.<name>] settings table: every one but the twins."""
    names = (n for role in ROLE_KEYS for n in kinds(role) if n != SIMULATED)
    return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class LabSettings:
    """Adapter choice per role plus the raw tables of each adapter's settings:

        [lab]
        acquisition = "nidaq"          # simulated | nidaq
        pose = "aruco"                 # simulated | aruco | bag
        robot = "manual"               # simulated | manual
        [lab.nidaq]   ...  NidaqSettings fields
        [lab.aruco]   ...  ArucoSettings fields (+ camera = 0 | "url", or images = [...])
        [lab.aruco.reference] / [lab.aruco.robot]   TagBundle fields
        [lab.bag]     ...  BagSettings fields
        [lab.manual]  ...  ManualSettings fields
    """

    acquisition: str = "simulated"
    pose: str = "simulated"
    robot: str = "simulated"
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for role in ROLE_KEYS:
            known = kinds(role)
            if getattr(self, role) not in known:
                raise ConfigError(f"lab.{role}: must be one of {', '.join(known)}; "
                                  f"got {getattr(self, role)!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "lab") -> LabSettings:
        lab = data.get("lab", {})
        if not isinstance(lab, dict):
            raise ConfigError(f"{source}: [lab] must be a table")
        roles = {k: v for k, v in lab.items() if k in ROLE_KEYS}
        tables = {k: v for k, v in lab.items() if k not in ROLE_KEYS}
        known = table_names()
        for name, table in tables.items():
            if name not in known or not isinstance(table, dict):
                raise ConfigError(f"{source}: lab.{name}: unknown key or not a table "
                                  f"(known: {', '.join(ROLE_KEYS + known)})")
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
