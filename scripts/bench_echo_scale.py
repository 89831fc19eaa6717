"""Time the loop with and without the factor graph's distance scale κ; prints JSON lines.

`ugw explore --backend factor-graph` on the combined mismatch of issue 17 (velocities −8 %,
5.2 mm plate stated as 6 mm; `--matched` for the simulator's own model) is run twice in
this process, `[propagation] online` on and off. Wrappers time, per call: the maps' add
of one measurement (`GatedMaps.add`: gate, beamforming map, grid, radius grid), the
session's add (`SlamSession.add`: iSAM2 update and, with κ, its marginal and the rescale
test), the re-hearing of every kept record at a new κ̂ (`GatedMaps.reheard`), and the
planner's replan. Each line gives count, median, 90th percentile and total; the last line
the ratios of the medians (on / off) and the re-hearings' share of the run's wall time.
The speed budget in docs (replan ≤ 10 ms, map update ≤ 1 ms) is that of the micro
benchmarks `bench_explorer.py` and `bench_mapping.py`, which κ does not touch.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from explorer.planning.planner import FrontierPlanner
from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config
from ugw_slam.estimation.session import SlamSession
from ugw_slam.mapping.gated import GatedMaps

TIMED = {"map_add": (GatedMaps, "add"), "reheard": (GatedMaps, "reheard"),
         "session_add": (SlamSession, "add"), "replan": (FrontierPlanner, "replan")}


def _wrap(times: dict[str, list[float]]) -> Callable[[], None]:
    """Time every call of the TIMED methods into `times`; returns the undo."""
    saved = {}
    for key, (cls, name) in TIMED.items():
        original = saved[key] = getattr(cls, name)

        def timed(self: Any, *args: Any, _f: Callable = original, _k: str = key,
                  **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return _f(self, *args, **kwargs)
            finally:
                times[_k].append(time.perf_counter() - t)
        setattr(cls, name, timed)

    def undo() -> None:
        for key, (cls, name) in TIMED.items():
            setattr(cls, name, saved[key])
    return undo


def run(config: Config) -> dict[str, Any]:
    """One run's timings: per TIMED key n, median_ms, p90_ms, total_s; steps and wall_s."""
    times: dict[str, list[float]] = {k: [] for k in TIMED}
    undo = _wrap(times)
    try:
        t0 = time.perf_counter()
        result = run_exploration(config)
        wall = time.perf_counter() - t0
    finally:
        undo()
    out: dict[str, Any] = {"online": config.propagation.online, "steps": result.steps,
                           "distance_m": round(result.distance_m[-1], 2),
                           "wall_s": round(wall, 2)}
    for key, v in times.items():
        ms = 1e3 * np.asarray(v)
        out[key] = ({"n": len(ms), "median_ms": round(float(np.median(ms)), 3),
                     "p90_ms": round(float(np.percentile(ms, 90)), 3),
                     "total_s": round(float(ms.sum()) / 1e3, 3)} if len(ms) else {"n": 0})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2, help="a tuning seed (default 2)")
    ap.add_argument("--robot", choices=("particle", "unicycle"), default="unicycle")
    ap.add_argument("--matched", action="store_true", help="the simulator's own model")
    args = ap.parse_args()
    truth = {} if args.matched else {"simulation.velocity_scale": 0.92,
                                     "simulation.thickness": 0.0052}
    base = Config().replace(seed=args.seed, **{"explorer.strategy": "pathgain",
                                               "backend.kind": "factor-graph",
                                               "robot.kind": args.robot}, **truth)
    rows = {on: run(base.replace(**{"propagation.online": on})) for on in (True, False)}
    for row in rows.values():
        print(json.dumps(row))
    on, off = rows[True], rows[False]
    print(json.dumps({
        "map_add_median_ratio": round(on["map_add"]["median_ms"] / off["map_add"]["median_ms"], 3),
        "session_add_median_ratio": round(on["session_add"]["median_ms"]
                                          / off["session_add"]["median_ms"], 3),
        "replan_median_ratio": round(on["replan"]["median_ms"] / off["replan"]["median_ms"], 3),
        "reheard_share_of_wall": round(on["reheard"].get("total_s", 0.0) / on["wall_s"], 3),
        "reheard_ms_per_measurement": round(1e3 * on["reheard"].get("total_s", 0.0)
                                            / max(on["steps"], 1), 2),
    }))


if __name__ == "__main__":
    main()
