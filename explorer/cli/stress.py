"""`ugw stress`: the fault-injection campaign, see explorer/experiments/stress.py.

Writes campaign.json before the first run and appends every finished run to runs.jsonl as
it finishes, so Ctrl-C keeps them and `--resume DIR` runs only the rest
(explorer.experiments.campaign). At the end: result.json (one row per scenario × strategy,
the settings and every run's outcome), runs.jsonl in job order, table.md, crashes.log and
stress.png. Exit code 3 when a run crashed or came closer than 5 cm to a true edge.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from explorer.cli.options import add_world_arguments, check_registered, world_overrides
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

if TYPE_CHECKING:
    from explorer.experiments.campaign import RunLog
    from explorer.experiments.stress import Cell

NAME = "stress"
HELP = ("fault-injection campaign: outlier/dropped echoes, tag noise/dropouts/jumps, DAQ "
        "timeouts/NaN records, wheel slip, model mismatch; crashes, margin violations, "
        "coverage and how the runs ended per scenario and strategy")
#: runs per scenario and strategy without --runs; strategies without --strategies
DEFAULT_RUNS = 20
DEFAULT_STRATEGIES = ("proposed",)


def _name_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from explorer.sim.faults import SCENARIOS

    parser.add_argument("--runs", type=int, default=None,
                        help="runs per scenario and strategy, seeds S..S+N-1 "
                             f"(default {DEFAULT_RUNS})")
    parser.add_argument("--scenarios", type=_name_list, default=None,
                        metavar="NAME[:STRENGTH],...",
                        help="scenarios, each at its default strength or NAME:STRENGTH "
                             f"(default: all of {', '.join(SCENARIOS)})")
    parser.add_argument("--strategies", type=_name_list, default=None,
                        help="comma-separated (default " + ",".join(DEFAULT_STRATEGIES) + ")")
    parser.add_argument("--resume", metavar="DIR", type=Path, default=None,
                        help="finish the interrupted campaign in DIR with its own settings "
                             "(runs already in DIR/runs.jsonl are not run again)")
    add_world_arguments(parser)
    g = parser.add_argument_group("execution")
    g.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all cores; 1 = in this process)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--plate, --start, --grid, --robot, --backend (shared with `ugw explore`)."""
    return world_overrides(args)


def campaign_log(args: argparse.Namespace, config: Config,
                 out: Path) -> tuple[list[Cell], RunLog]:
    """The cells and the `RunLog` of this campaign: resumed from --resume DIR, or new."""
    from explorer.cli.benchmark import check_resumed
    from explorer.experiments.benchmark import check_jobs
    from explorer.experiments.campaign import CampaignSpec, RunLog
    from explorer.experiments.stress import Cell, all_cells

    given = None if args.scenarios is None else [Cell.parse(s) for s in args.scenarios]
    log = None
    if args.resume is not None:
        log = RunLog.resume(out, NAME)
        spec = log.spec
        cells = [Cell(name, strength) for name, strength in spec.scenarios]
        spec.check_flag("--runs", args.runs, spec.runs)
        spec.check_flag("--strategies", None if args.strategies is None
                        else tuple(dict.fromkeys(args.strategies)), spec.strategies, ",".join)
        spec.check_flag("--scenarios", given, cells,
                        lambda cs: ",".join(c.label for c in cs))
        check_resumed(args, config, spec)
    else:
        cells = all_cells() if given is None else given
        spec = CampaignSpec(NAME, tuple(dict.fromkeys(args.strategies or DEFAULT_STRATEGIES)),
                            DEFAULT_RUNS if args.runs is None else args.runs, config.seed,
                            tuple((c.scenario, c.strength) for c in cells))
    check_registered("--strategies", spec.strategies, "strategy")
    check_jobs(spec.strategies, spec.runs, args.workers)
    if not cells:
        raise ConfigError("--scenarios: need at least one scenario")
    return cells, log if log is not None else RunLog.start(out, spec)


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.cli.common import EXIT_FAULT, EXIT_OK
    from explorer.experiments.benchmark import SAFETY_DISTANCE_M
    from explorer.experiments.stress import run_campaign, write_outputs

    cells, log = campaign_log(args, config, out)
    spec = log.spec
    campaign = run_campaign(config, cells, spec.strategies, spec.runs, workers=args.workers,
                            progress=not args.no_progress, log=log)
    write_outputs(campaign, out)
    rows = campaign.rows()
    resumed = f"; {campaign.resumed} runs resumed" if campaign.resumed else ""
    print(f"ugw stress: {len(cells)} scenarios x {len(campaign.strategies)} strategies x "
          f"{spec.runs} runs in {campaign.wall_time_s:.0f} s{resumed}")
    for row in rows:
        edge = row["min_edge_distance_m"]
        print(f"  {row['scenario']:>14} {row['strength']:<5g} {row['strategy']:>9}: "
              f"crashes {row['crashes']}, margin violations {row['margin_violations']}, "
              f"min edge {'—' if edge is None else f'{100 * edge:.1f} cm'}, "
              f"coverage {100 * (row['coverage'] or 0.0):.1f} %")
    print(f"  wrote {out / 'result.json'}, runs.jsonl, table.md, crashes.log, stress.png")
    crashes = sum(r["crashes"] for r in rows)
    unsafe = sum(r["margin_violations"] for r in rows)
    if crashes or unsafe:
        print(f"ugw stress: {crashes} crashed run(s), {unsafe} run(s) closer than "
              f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge (exit code 3; see crashes.log, "
              "result.json)", file=sys.stderr)
        return EXIT_FAULT
    return EXIT_OK
