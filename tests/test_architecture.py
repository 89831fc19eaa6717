"""The layering the architecture promises: deciding modules cannot reach the simulated world.

The import graph is read from the source (every import statement, also inside functions),
and followed transitively from each deciding module; a strategy is run on a context that
holds beliefs only.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from explorer.planning.strategies import STRATEGIES, PlanningContext, make_strategy
from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ugw_slam", "explorer")
#: the packages that decide: what to sense, where the robot is, what is mapped, where to go
DECIDING = ("explorer.planning", "explorer.engine", "ugw_slam.mapping", "ugw_slam.estimation",
            "ugw_slam.sensing")
#: the simulated world: truth lives only here
SIMULATED = ("explorer.sim", "ugw_slam.simulation")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """Module → the project modules it imports (absolute and relative imports)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for target in names:
                resolved = _resolve(target, modules)
                if resolved is not None and resolved != name:
                    targets.add(resolved)
        graph[name] = targets
    return graph


def _within(module: str, packages: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in packages)


def reachable(graph: dict[str, set[str]], start: str) -> dict[str, str]:
    """Every module reachable from `start`, with the module that imports it first."""
    seen, stack = {start: ""}, [start]
    while stack:
        here = stack.pop()
        for there in sorted(graph.get(here, ())):
            if there not in seen:
                seen[there] = here
                stack.append(there)
    return seen


def test_the_graph_sees_imports_inside_functions() -> None:
    graph = import_graph()
    # explorer.sim.run imports tqdm inside a function and the engine at module level
    assert "explorer.engine.explorer" in graph["explorer.sim.run"]
    assert "ugw_slam.simulation.simulator" in graph["explorer.sim.world"]
    # the check would catch a leak: the simulated world reaches itself from its runner
    assert "explorer.sim.world" in reachable(graph, "explorer.sim.run")


def test_no_deciding_module_reaches_the_simulated_world() -> None:
    graph = import_graph()
    deciding = [m for m in graph if _within(m, DECIDING)]
    assert len(deciding) >= 30   # the layout holds the deciding modules where it says
    leaks = []
    for module in deciding:
        via = reachable(graph, module)
        for target in via:
            if _within(target, SIMULATED):
                chain, here = [target], target
                while via[here]:
                    here = via[here]
                    chain.append(here)
                leaks.append(" <- ".join(chain))
    assert not leaks, "\n".join(leaks)


CANDIDATES = np.array([[0.3, 0.3], [0.8, 0.5], [0.5, 0.8]])


def _context() -> PlanningContext:
    spec = GridSpec.around(np.array([0.5, 0.5]), 0.6, 0.02)
    probability = np.full(spec.shape, 0.5)
    estimate = Plate.rectangle(1.0, 1.0)
    echoes = np.array([[0.2, 0.2, 0.2], [0.25, 0.2, 0.2]])
    return PlanningContext(CANDIDATES, np.array([0.2, 0.2]), probability, spec, estimate,
                           heading=0.7, echoes=echoes)


def test_a_planning_context_holds_no_truth() -> None:
    names = {f.name for f in dataclasses.fields(PlanningContext)}
    assert names == {"candidates", "sensor_xy", "probability", "spec", "plate_estimate",
                     "heading", "echoes", "side_votes"}


@pytest.mark.parametrize("name", [n for n in STRATEGIES.names() if n != "prior"])
def test_every_strategy_chooses_from_beliefs_alone(name: str) -> None:
    strategy = make_strategy(name, Config())
    ctx = _context()
    k = strategy.choose(ctx, np.random.default_rng(0))
    assert 0 <= k < len(CANDIDATES)
    # no side effects: asked again with the same generator state, the same answer
    assert strategy.choose(ctx, np.random.default_rng(0)) == k
    strategy.accept(ctx, k)


def test_prior_takes_its_plate_as_an_explicit_prior_map() -> None:
    from ugw_slam.core.errors import ConfigError

    with pytest.raises(ConfigError, match="prior map"):
        make_strategy("prior", Config())
    drawing = Plate.rectangle(2.0, 2.0)
    strategy = make_strategy("prior", Config(), prior=drawing)
    assert strategy.plate(_context()) is drawing
