"""Cost of the live loop on the simulated adapters versus the simulated loop, on one core.

Runs `run_exploration` and `LiveRun` (all twins, recording to a temporary dataset) on the
same configuration and prints one JSON line: {"explore_s", "live_s" (the whole run,
including the final map rebuild), "final_estimate_s" (that rebuild alone), "measurements",
"live_ms_per_measurement", "explore_ms_per_measurement", "coverage", "distance_m",
"seed"}. The two runs differ in their paths (the twins' tracker is noisy), so compare the
per-measurement figures.

    python scripts/bench_live.py [--seed 0]
"""

from __future__ import annotations

import os

# One core: BLAS threads contend badly on a shared machine (set before numpy loads).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from explorer.live import LiveRun  # noqa: E402
from explorer.sim.run import run_exploration  # noqa: E402
from ugw_slam.core.config import Config  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cfg = Config().replace(seed=args.seed)
    t0 = time.perf_counter()
    sim = run_exploration(cfg)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run = LiveRun(cfg, Path(tmp) / "live.h5")
        t2 = time.perf_counter()
        result = run.run()
        t3 = time.perf_counter()
        run.final_estimate()
        t4 = time.perf_counter()
    e = result.exploration
    print(json.dumps({
        "explore_s": round(t1 - t0, 3), "live_s": round(t3 - t2, 3),
        "final_estimate_s": round(t4 - t3, 3), "measurements": e.steps,
        "live_ms_per_measurement": round(1e3 * (t3 - t2) / max(e.steps, 1), 2),
        "explore_ms_per_measurement": round(1e3 * (t1 - t0) / max(sim.steps, 1), 2),
        "coverage": round(e.coverage[-1], 4) if e.coverage else 0.0,
        "distance_m": round(e.distance_m[-1], 3) if e.distance_m else 0.0,
        "seed": args.seed}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
