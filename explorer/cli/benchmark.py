"""`ugw benchmark`: Monte-Carlo comparison of exploration strategies (Tables 3.2 / 4.1).

Writes campaign.json (what the campaign is) before the first run and appends every finished
run to runs.jsonl as it finishes, so Ctrl-C keeps them and `--resume DIR` runs only the
rest (explorer.experiments.campaign). At the end: result.json (the summary), runs.jsonl in
(strategy, seed) order, table.md, table.csv (numbers only) and coverage.png; the oracle row
is the physical bound of explorer.experiments.oracle. Exit code 3 when a run came closer
than 5 cm to a true edge or left the plate.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from explorer.cli.options import add_world_arguments, check_registered, registered, world_overrides
from explorer.experiments.benchmark import DEFAULT_STRATEGIES
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

if TYPE_CHECKING:
    from explorer.experiments.campaign import CampaignSpec, RunLog

NAME = "benchmark"
HELP = ("Monte-Carlo comparison of strategies: c70/c80/c83 tables, coverage-vs-distance "
        "bands, the physical bound; on all cores or a Dask cluster")
#: runs per strategy without --runs
DEFAULT_RUNS = 50
#: the flags of `add_world_arguments` (argparse destinations)
_WORLD_FLAGS = ("plate", "start", "heading", "grid", "robot", "backend")


def _strategy_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=None,
                        help=f"explorations per strategy, seeds 0..N-1 (default {DEFAULT_RUNS})")
    parser.add_argument("--strategies", type=_strategy_list, default=None,
                        help="comma-separated, from " + ", ".join(registered("strategy"))
                        + " (default " + ",".join(DEFAULT_STRATEGIES) + "; pathgain is the "
                        "planner beyond the thesis, docs/planner.md)")
    parser.add_argument("--resume", metavar="DIR", type=Path, default=None,
                        help="finish the interrupted benchmark in DIR with its own settings "
                             "(runs already in DIR/runs.jsonl are not run again)")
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


def check_resumed(args: argparse.Namespace, config: Config, spec: CampaignSpec) -> None:
    """ConfigError if --seed or world flags given with --resume contradict the campaign, or
    if its config.toml does not start at the campaign's first seed."""
    spec.check_flag("--seed", args.seed, spec.first_seed)
    if config.seed != spec.first_seed:
        raise ConfigError(f"{args.resume / 'config.toml'}: seed {config.seed} is not the "
                          f"first seed {spec.first_seed} of the campaign")
    for flag in _WORLD_FLAGS:
        alone = argparse.Namespace(**{f: getattr(args, f) if f == flag else None
                                      for f in _WORLD_FLAGS})
        changes = world_overrides(alone)
        if changes and config.replace(**changes) != config:
            raise ConfigError(f"--resume: --{flag} contradicts {args.resume / 'config.toml'} "
                              f"(the campaign's world); leave --{flag} out")


def campaign_log(args: argparse.Namespace, config: Config, out: Path) -> RunLog:
    """The `RunLog` of this benchmark: resumed from --resume DIR, or a new one in `out`."""
    from explorer.experiments.benchmark import check_jobs
    from explorer.experiments.campaign import CampaignSpec, RunLog

    if args.resume is not None:
        log = RunLog.resume(out, NAME)
        spec = log.spec
        spec.check_flag("--runs", args.runs, spec.runs)
        spec.check_flag("--strategies", None if args.strategies is None
                        else tuple(dict.fromkeys(args.strategies)), spec.strategies, ",".join)
        check_resumed(args, config, spec)
        check_registered("--strategies", spec.strategies, "strategy")
        check_jobs(spec.strategies, spec.runs, args.workers, args.scheduler)
        return log
    strategies = tuple(dict.fromkeys(args.strategies or DEFAULT_STRATEGIES))
    runs = DEFAULT_RUNS if args.runs is None else args.runs
    check_registered("--strategies", strategies, "strategy")
    check_jobs(strategies, runs, args.workers, args.scheduler)
    return RunLog.start(out, CampaignSpec(NAME, strategies, runs, config.seed))


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.cli.common import EXIT_FAULT, EXIT_OK
    from explorer.experiments.benchmark import SAFETY_DISTANCE_M, run_benchmark
    from explorer.experiments.tables import write_outputs

    log = campaign_log(args, config, out)
    spec = log.spec
    result = run_benchmark(config, spec.strategies, spec.runs, workers=args.workers,
                           scheduler=args.scheduler, progress=not args.no_progress, log=log)
    write_outputs(result, out)
    resumed = f"; {result.resumed} runs resumed from {out / 'runs.jsonl'}" if result.resumed else ""
    print(f"ugw benchmark: {spec.runs} runs x {len(spec.strategies)} strategies on the "
          f"{config.explorer.grid} grid in {result.wall_time_s:.1f} s ({result.executor}"
          f"{resumed})")
    for name in result.strategies:
        s = result.summaries[name]
        cs = ", ".join(f"c{round(t * 100)} "
                       + (f"{s.c[t].mean:.2f} m" if s.c[t].n_reached else "n/a")
                       + f" ({s.c[t].n_reached}/{s.n_runs})" for t in result.targets)
        print(f"  {name:>9}: {cs}; final {100 * s.final_coverage_mean:.1f} %; "
              f"min edge {100 * s.min_edge_distance_m:.1f} cm; {s.mean_run_time_s:.1f} s/run")
    bound = ", ".join(f"c{round(t * 100)} "
                      + ("n/a" if o.distance_m is None else f"{o.distance_m:.2f} m")
                      for t, o in result.oracle.items())
    print(f"     oracle: {bound}")
    if result.oracle_grid:
        on_grid = ", ".join(f"c{round(t * 100)} " + ("n/a" if c is None else f"{c:.2f} m")
                            for t, c in result.oracle_grid.items())
        print(f"    on grid: {on_grid} (the oracle's paths on the occupancy grid)")
    print(f"  wrote {out / 'table.md'}, table.csv, result.json, runs.jsonl, coverage.png")
    if result.unsafe_runs:
        print(f"ugw benchmark: {len(result.unsafe_runs)} run(s) came closer than "
              f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge or left the plate (a defect; "
              "exit code 3): "
              + ", ".join(f"{r.strategy}#{r.seed}" for r in result.unsafe_runs[:10]),
              file=sys.stderr)
        return EXIT_FAULT
    return EXIT_OK
