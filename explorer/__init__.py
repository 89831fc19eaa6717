"""Autonomous exploration: planning, the engine, the simulated world, live runs, experiments.

The names below are the stable API for research scripts (docs/tutorial.md); everything else
is reached through its module. They are imported on first use, so importing a submodule
(``explorer.planning``) pulls in nothing else, and neither does ``import explorer``.

- `run_exploration`, `load_result`, `ExplorationResult`: one simulated exploration, and its
  result.json read back.
- `run_benchmark`, `table_markdown`: the Monte-Carlo comparison of ``ugw benchmark`` and its
  table.
- `Strategy`, `PlanningContext`: the contract of a goal-selection strategy (register one
  with ``ugw_slam.register("strategy", name)``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__all__ = ["ExplorationResult", "PlanningContext", "Strategy", "load_result", "run_benchmark",
           "run_exploration", "table_markdown"]

#: public name -> the module that defines it
_HOMES = {"ExplorationResult": "explorer.engine.result", "load_result": "explorer.engine.result",
          "PlanningContext": "explorer.planning.strategies",
          "Strategy": "explorer.planning.strategies",
          "run_benchmark": "explorer.experiments.benchmark",
          "table_markdown": "explorer.experiments.tables",
          "run_exploration": "explorer.sim.run"}

if TYPE_CHECKING:
    from explorer.engine.result import ExplorationResult, load_result
    from explorer.experiments.benchmark import run_benchmark
    from explorer.experiments.tables import table_markdown
    from explorer.planning.strategies import PlanningContext, Strategy
    from explorer.sim.run import run_exploration
else:
    from ugw_slam import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, _HOMES)
