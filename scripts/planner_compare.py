"""Compare exploration strategies on one configuration, in this process, seeds 0 … N−1.

    python scripts/planner_compare.py --runs 10 --strategies pathgain,proposed,prior \
        --set explorer.max_distance=3.0 --set explorer.grid=inplate

Prints one JSON object: per strategy the runs, c70/c80 mean ± sample std over the runs that
reach them, the share of runs reaching 80 %, and the smallest true edge distance (the
numbers of docs/planner.md). `ugw benchmark` does the same on all cores with the oracle row.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from explorer.experiments.metrics import distance_to_coverage
from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config


def _value(text: str) -> object:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _stat(values: list[float | None]) -> dict[str, float | int | None]:
    v = np.array([x for x in values if x is not None], dtype=float)
    return {"mean": float(v.mean()) if v.size else None,
            "std": float(v.std(ddof=1)) if v.size > 1 else None, "reached": int(v.size)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--strategies", default="pathgain,proposed,prior")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = parser.parse_args()
    overrides = {k: _value(v) for k, v in (item.split("=", 1) for item in args.set)}
    summary = {}
    for name in args.strategies.split(","):
        c70, c80, edge = [], [], []
        for seed in range(args.runs):
            config = Config().replace(seed=seed, **{"explorer.strategy": name, **overrides})
            r = run_exploration(config)
            c70.append(distance_to_coverage(r.distance_m, r.coverage, 0.7))
            c80.append(distance_to_coverage(r.distance_m, r.coverage, 0.8))
            edge.append(r.min_edge_distance_m)
        summary[name] = {"runs": args.runs, "c70_m": _stat(c70), "c80_m": _stat(c80),
                         "share_c80": _stat(c80)["reached"] / args.runs,
                         "min_edge_m": float(min(edge))}
    print(json.dumps({"overrides": overrides, "strategies": summary}, indent=2))


if __name__ == "__main__":
    main()
