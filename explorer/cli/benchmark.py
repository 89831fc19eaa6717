"""`ugw benchmark`: Monte-Carlo comparison of exploration strategies (Tables 3.2 / 4.1).

Writes results.json (every run's trace), result.json (the summary), table.md, table.csv
and coverage.png into --out; the oracle row is the physical bound of explorer.experiments.oracle.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from explorer.cli.options import add_world_arguments, check_registered, registered, world_overrides
from explorer.experiments.benchmark import DEFAULT_STRATEGIES
from ugw_slam.core.config import Config

NAME = "benchmark"
HELP = ("Monte-Carlo comparison of strategies: c70/c80/c83 tables, coverage-vs-distance "
        "bands, the physical bound; on all cores or a Dask cluster")


def _strategy_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=50,
                        help="explorations per strategy, seeds 0..N-1 (default 50)")
    parser.add_argument("--strategies", type=_strategy_list,
                        default=list(DEFAULT_STRATEGIES),
                        help="comma-separated, from " + ", ".join(registered("strategy"))
                        + " (default " + ",".join(DEFAULT_STRATEGIES) + "; pathgain is the "
                        "planner beyond the thesis, docs/planner.md)")
    add_world_arguments(parser)
    g = parser.add_argument_group("execution")
    g.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all cores; 1 = in this process)")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on an existing Dask distributed cluster, e.g. tcp://host:8786")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--plate, --start, --grid, --robot, --backend (shared with `ugw explore`)."""
    return world_overrides(args)


def _check_strategies(names: list[str]) -> None:
    """ConfigError naming --strategies and the known names for an unregistered strategy."""
    check_registered("--strategies", names, "strategy")


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.experiments.benchmark import SAFETY_DISTANCE_M, run_benchmark, write_outputs

    _check_strategies(args.strategies)
    result = run_benchmark(config, args.strategies, args.runs, workers=args.workers,
                           scheduler=args.scheduler, progress=not args.no_progress)
    write_outputs(result, out)
    print(f"ugw benchmark: {args.runs} runs x {len(args.strategies)} strategies on the "
          f"{config.explorer.grid} grid in {result.wall_time_s:.1f} s ({result.executor})")
    for name in result.strategies:
        s = result.summaries[name]
        cs = ", ".join(f"c{round(t * 100)} {s.c[t].mean:.2f} m ({s.c[t].n_reached}/{s.n_runs})"
                       for t in result.targets)
        print(f"  {name:>9}: {cs}; final {100 * s.final_coverage_mean:.1f} %; "
              f"min edge {100 * s.min_edge_distance_m:.1f} cm; {s.mean_run_time_s:.1f} s/run")
    bound = ", ".join(f"c{round(t * 100)} "
                      + ("n/a" if o.distance_m is None else f"{o.distance_m:.2f} m")
                      for t, o in result.oracle.items())
    print(f"     oracle: {bound}")
    print(f"  wrote {out / 'table.md'}, table.csv, results.json, coverage.png")
    if result.unsafe_runs:
        print(f"ugw benchmark: warning: {len(result.unsafe_runs)} run(s) came closer than "
              f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge (a defect): "
              + ", ".join(f"{r.strategy}#{r.seed}" for r in result.unsafe_runs[:10]),
              file=sys.stderr)
    return 0
