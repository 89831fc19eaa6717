"""`ugw record`: record a dataset along a given path through the adapters, without exploring.

For lab data collection: the sensor is driven through the goals of a lawn-mower path on the
plate ([plate] width/height, `--margin`, `--spacing`; the path generator of `ugw
simulate-dataset`) or through the goals of a CSV file (`--goals`: one "x,y" per line, metres,
plate frame; blank lines, '#' comments and one header line are skipped), with one
measurement every explorer.measure_step of travel. Same adapters, outputs, progress line,
Ctrl-C handling and exit codes as `ugw live`; result.json's stopped_because is "path_done"
when the whole path was recorded.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from explorer.cli.live import add_live_arguments, run_live
from explorer.cli.options import add_world_arguments, world_overrides
from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError

NAME = "record"
HELP = "record a dataset along a lawn-mower path or CSV goals through the adapters"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_world_arguments(parser)
    g = parser.add_argument_group("path")
    g.add_argument("--goals", type=Path, metavar="FILE.csv",
                   help="sensor goals x,y [m] in the plate frame, one per line "
                        "(default: a lawn-mower path on the plate)")
    g.add_argument("--margin", type=float, default=0.2,
                   help="lawn-mower path: distance from the edges [m] (default 0.2)")
    g.add_argument("--spacing", type=float, default=0.15,
                   help="lawn-mower path: distance between rows [m] (default 0.15)")
    add_live_arguments(parser)


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    return world_overrides(args)


def read_goals(path: Path) -> np.ndarray:
    """(N, 2) goals from a CSV of "x,y" lines; UgwError naming the file and line."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise UgwError(f"{path}: cannot read goals ({exc.strerror})") from None
    goals = []
    for n, line in enumerate(lines, start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        parts = [p.strip() for p in text.split(",")]
        try:
            x, y = (float(p) for p in parts)
        except ValueError:
            if not goals and n == next(i for i, s in enumerate(lines, 1)
                                       if s.split("#", 1)[0].strip()):
                continue  # a header line
            raise UgwError(f"{path}: line {n}: expected x,y in metres, got {line!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise UgwError(f"{path}: line {n}: goal ({x}, {y}) is not finite")
        goals.append((x, y))
    if not goals:
        raise UgwError(f"{path}: no goals (expected one x,y line per goal)")
    return np.array(goals, dtype=float)


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.live import lawnmower_goals, plate_goals

    given = read_goals(args.goals) if args.goals is not None else None

    def goals(simulated: bool) -> np.ndarray:
        if given is not None:
            return plate_goals(config, given, simulated=simulated, what=f"{args.goals}: goal")
        return lawnmower_goals(config, margin=args.margin, spacing=args.spacing,
                               simulated=simulated)

    return run_live(args, config, out, NAME, goals)
