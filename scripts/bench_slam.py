"""Time one factor-graph (iSAM2) update at 1000 poses; prints one JSON line.

A synthetic drive (CCW loops in the default plate, 5 %·ℓ / 2°/m odometry noise, the first
echo and, as the exploration loop passes by default (backend.further_echoes), the second
echo, here the second-nearest edge + N(0, 0.3 mm); `--first-only` for one echo) is fed to
FactorGraphBackend; after `--warmup` measurements the next
`--measure` calls of `add()` (odometry factor + echo factor + iSAM2 update + association)
are timed (wall clock, and the thread's CPU time, which other load on the machine does not
inflate). Target: median ≤ 5 ms. The odometry factors are the biased CustomFactors of the
backend (backend.odometry_bias); `--no-odometry-bias` times built-in BetweenFactorPose2s.
The max comes from updates in which iSAM2 relinearises many odometry factors at once.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ugw_slam.core.config import BackendConfig
from ugw_slam.core.geometry import sensor_position
from ugw_slam.estimation.echo_model import rectangle_params, rectangle_plate, sensor_edge_distances
from ugw_slam.estimation.factor_graph import FactorGraphBackend
from ugw_slam.simulation.drive import loop_drive


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warmup", type=int, default=1000, help="poses before timing")
    ap.add_argument("--measure", type=int, default=200, help="timed updates")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--first-only", action="store_true", help="the first echo only")
    ap.add_argument("--no-odometry-bias", action="store_true",
                    help="BetweenFactorPose2 odometry without the bias variable")
    args = ap.parse_args()
    cfg = BackendConfig(odometry_bias=not args.no_odometry_bias,
                        further_echoes=not args.first_only)
    n = args.warmup + args.measure
    rng = np.random.default_rng(args.seed)
    plate, drive = loop_drive(cfg, rng, loops=n // 120 + 1)
    sensors = sensor_position(drive.poses, (0.32, 0.0))
    second = np.array([np.sort(sensor_edge_distances(s, rectangle_params(plate)))[1]
                       for s in sensors]) + rng.normal(0.0, 3e-4, len(sensors))
    perturb = np.array([np.deg2rad(1.0), 0.02, -0.03, 0.03, -0.02])
    fg = FactorGraphBackend(cfg, (0.32, 0.0), drive.start)
    ms, cpu_ms = [], []
    for i in range(n):
        t0, c0 = time.perf_counter(), time.thread_time()
        echoes = [float(drive.echoes[i])] + ([] if args.first_only else [float(second[i])])
        fg.add(drive.odometry[i], echoes)
        if i >= args.warmup:
            ms.append(1e3 * (time.perf_counter() - t0))
            cpu_ms.append(1e3 * (time.thread_time() - c0))
        if i == 50:
            fg.initialize_plate(rectangle_plate(rectangle_params(plate) + perturb))
    t0 = time.perf_counter()
    fg.poses()
    poses_ms = 1e3 * (time.perf_counter() - t0)
    print(json.dumps({"bench": "isam2_update", "poses": args.warmup, "updates": len(ms),
                      "median_ms": round(float(np.median(ms)), 3),
                      "p90_ms": round(float(np.percentile(ms, 90)), 3),
                      "max_ms": round(float(np.max(ms)), 3),
                      "cpu_median_ms": round(float(np.median(cpu_ms)), 3),
                      "cpu_max_ms": round(float(np.max(cpu_ms)), 3),
                      "poses_readout_ms": round(poses_ms, 3),
                      "relinearize_threshold": cfg.relinearize_threshold,
                      "relinearize_skip": cfg.relinearize_skip,
                      "relinearize_plate_theta_deg": cfg.relinearize_plate_theta_deg,
                      "odometry_bias": cfg.odometry_bias,
                      "echoes_per_measurement": 1 if args.first_only else 2}))


if __name__ == "__main__":
    main()
