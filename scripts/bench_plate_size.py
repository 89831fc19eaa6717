"""Time per measurement and peak memory of `ugw explore` against the plate's size.

Runs the same exploration (ground-truth poses, no figures) on the default 1.7 × 1 m plate and
on larger ones, each in its own process (so that the peak resident memory is its own), and
prints one JSON line per plate with the mean time per measurement (the run's wall time,
simulated records and sensing included, over its measurements; no figures), the peak
memory, and the ratio of the time per measurement to the first plate's (issue 18: ≤ 1.5 for
10 × 2.5 m against the default plate).

    python scripts/bench_plate_size.py --strategy pathgain --max-distance 12
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

PLATES = {"1.7x1.0": (0.2, 0.2), "3.0x1.5": (0.3, 0.3), "6.0x2.5": (0.3, 0.3),
          "10.0x2.5": (0.4, 0.4)}


def one(plate: str, start: tuple[float, float], strategy: str, max_distance: float,
        seed: int) -> dict:
    """One run in this process: the exploration's wall time per measurement and its peak."""
    from explorer.sim.run import run_exploration
    from ugw_slam.core.config import Config

    w, h = (float(v) for v in plate.split("x"))
    config = Config().replace(**{
        "seed": seed, "plate.width": w, "plate.height": h, "explorer.start_x": start[0],
        "explorer.start_y": start[1], "explorer.strategy": strategy,
        "explorer.max_distance": max_distance})
    t0 = time.perf_counter()
    result = run_exploration(config)
    wall = time.perf_counter() - t0
    n = len(result.distance_m)
    return {"plate": plate, "strategy": strategy, "seed": seed, "measurements": n,
            "distance_m": round(result.distance_m[-1], 2),
            "coverage": round(result.coverage[-1], 4), "stopped": result.stopped_because,
            "ms_per_measurement": round(1000 * wall / max(n, 1), 2),
            "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--strategy", default="pathgain")
    parser.add_argument("--max-distance", type=float, default=12.0,
                        help="explorer.max_distance of every run [m] (default 12)")
    parser.add_argument("--seed", type=int, default=10000, help="report seed (default 10000)")
    parser.add_argument("--plates", default=",".join(PLATES),
                        help=f"comma-separated, from {', '.join(PLATES)}")
    parser.add_argument("--one", help=argparse.SUPPRESS)   # the child process's plate
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(args.one, PLATES[args.one], args.strategy, args.max_distance,
                             args.seed)))
        return
    base = None
    for plate in args.plates.split(","):
        if plate not in PLATES:
            parser.error(f"--plates: unknown plate {plate!r} (known: {', '.join(PLATES)})")
        out = subprocess.run([sys.executable, __file__, "--one", plate, "--strategy",
                              args.strategy, "--max-distance", str(args.max_distance),
                              "--seed", str(args.seed)], capture_output=True, text=True,
                             check=True)
        row = json.loads(out.stdout.strip().splitlines()[-1])
        base = row["ms_per_measurement"] if base is None else base
        row["ratio_to_first"] = round(row["ms_per_measurement"] / base, 2)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
