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
else:
    def __getattr__(name: str) -> Any:
        """Import a public name from its home module on first use (`_HOMES`)."""
        if name not in _HOMES:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        import importlib

        value = getattr(importlib.import_module(_HOMES[name]), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    """The module's names with the public ones not imported yet."""
    return sorted({*globals(), *__all__})
