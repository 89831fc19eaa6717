"""UGW-SLAM: plate mapping and localisation with ultrasonic guided (Lamb) waves.

The names below are the stable API for research scripts (docs/tutorial.md); everything else
is reached through its module. They are imported on first use, so importing a submodule
(``ugw_slam.core.errors``) costs no more than before.

- `Config`, `load_config`: the typed configuration and its TOML loader with overrides.
- `process_dataset`, `ProcessResult`: offline processing of a recorded dataset.
- `register`: decorator adding a strategy, detector, backend, grid, robot or adapter to the
  registry of its role.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

__all__ = ["Config", "ProcessResult", "load_config", "process_dataset", "register"]

#: public name -> the module that defines it
_HOMES = {"Config": "ugw_slam.core.config", "load_config": "ugw_slam.core.config",
          "ProcessResult": "ugw_slam.offline", "process_dataset": "ugw_slam.offline",
          "register": "ugw_slam.core.registry"}

if TYPE_CHECKING:
    from ugw_slam.core.config import Config, load_config
    from ugw_slam.core.registry import register
    from ugw_slam.offline import ProcessResult, process_dataset


def lazy_exports(package: str, homes: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level `__getattr__` and `__dir__` (PEP 562) of `package` for the public
    names of `homes` (name → home module): a name is imported on first use and then kept.
    Here, not in a submodule, so that importing the packages imports nothing else."""
    module = sys.modules[package]

    def __getattr__(name: str) -> Any:
        if name not in homes:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(homes[name]), name)
        setattr(module, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(module), *homes})

    return __getattr__, __dir__


if not TYPE_CHECKING:
    __getattr__, __dir__ = lazy_exports(__name__, _HOMES)
