"""`ugw stress`: the fault-injection campaign, see explorer/experiments/stress.py.

Writes stress.json (one row per scenario × strategy), result.json (the rows, the settings
and every run), table.md, crashes.log and stress.png into --out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from explorer.cli.options import add_world_arguments, check_registered, world_overrides
from ugw_slam.core.config import Config

NAME = "stress"
HELP = ("fault-injection campaign: outlier/dropped echoes, tag noise/dropouts/jumps, DAQ "
        "timeouts/NaN records, wheel slip, model mismatch; crashes, margin violations, "
        "coverage and how the runs ended per scenario and strategy")


def _name_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from explorer.sim.faults import SCENARIOS

    parser.add_argument("--runs", type=int, default=20,
                        help="runs per scenario and strategy, seeds S..S+N-1 (default 20)")
    parser.add_argument("--scenarios", type=_name_list, default=None,
                        metavar="NAME[:STRENGTH],...",
                        help="scenarios, each at its default strength or NAME:STRENGTH "
                             f"(default: all of {', '.join(SCENARIOS)})")
    parser.add_argument("--strategies", type=_name_list, default=["proposed"],
                        help="comma-separated (default proposed)")
    add_world_arguments(parser)
    g = parser.add_argument_group("execution")
    g.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all cores; 1 = in this process)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--plate, --start, --grid, --robot, --backend (shared with `ugw explore`)."""
    return world_overrides(args)


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.experiments.benchmark import SAFETY_DISTANCE_M
    from explorer.experiments.stress import Cell, all_cells, run_campaign, write_outputs

    check_registered("--strategies", args.strategies, "strategy")
    cells = all_cells() if args.scenarios is None else [Cell.parse(s) for s in args.scenarios]
    campaign = run_campaign(config, cells, args.strategies, args.runs, workers=args.workers,
                            progress=not args.no_progress)
    write_outputs(campaign, out)
    rows = campaign.rows()
    print(f"ugw stress: {len(cells)} scenarios x {len(campaign.strategies)} strategies x "
          f"{args.runs} runs in {campaign.wall_time_s:.0f} s")
    for row in rows:
        edge = row["min_edge_distance_m"]
        print(f"  {row['scenario']:>14} {row['strength']:<5g} {row['strategy']:>9}: "
              f"crashes {row['crashes']}, margin violations {row['margin_violations']}, "
              f"min edge {'—' if edge is None else f'{100 * edge:.1f} cm'}, "
              f"coverage {100 * (row['coverage'] or 0.0):.1f} %")
    print(f"  wrote {out / 'stress.json'}, table.md, result.json, crashes.log, stress.png")
    crashes = sum(r["crashes"] for r in rows)
    unsafe = sum(r["margin_violations"] for r in rows)
    if crashes or unsafe:
        print(f"ugw stress: warning: {crashes} crashed run(s), {unsafe} run(s) closer than "
              f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge (see crashes.log, result.json)",
              file=sys.stderr)
    return 0
