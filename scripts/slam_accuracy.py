"""SLAM accuracy of the exploration loop without a tracker; prints one JSON line per backend.

Every run explores the default plate (`ugw explore` defaults) with drifting wheel odometry
(backend.odometry_translation_noise 5 % of distance, odometry_rotation_noise_deg_per_m
2°/m; model in explorer/sim/robot.py) and one pose backend: dead-reckoning (no SLAM), the
factor graph (gtsam iSAM2) and the EKF (filterpy). Seeds `--seed` … `--seed + runs − 1`.

Per backend: {"backend", "outlier_rate", "ate_rmse_m", "max_corner_error_m", "coverage",
"min_edge_distance_m", ...} with {"mean", "worst"} over the runs ("worst" is the largest
error, the smallest coverage and the smallest true edge distance). ate_rmse_m and
max_corner_error_m are in the world frame (the targets); "..._aligned" after the SE(2)
alignment of the estimated onto the true trajectory. A run without a plate estimate counts
as an infinite corner error; a run that raises a UgwError counts as failed (worst numbers,
the message in stopped_because). `--outliers 0.1` replaces 10 % of the detected first
echoes, and on separate draws 10 % of the second echoes (which the backend hears with
backend.further_echoes), by outliers uniform in OUTLIER_RANGE (seeded per run; the loop's
echo gate and the backend see them like any echo); `--outlier-rate` instead asks the
simulator for spurious echoes in the signal (simulation.outlier_rate). `--set
section.key=value` (repeatable) overrides a config value in every run and is echoed as "set"
in the JSON line. Runs go to a process pool (one BLAS thread per worker).
Targets for factor-graph: ATE ≤ 2 cm, corner error ≤ 2 cm, coverage ≥ 0.8, no run below
5 cm from a true edge.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ugw_slam.evaluation.echo_accuracy import OUTLIER_RANGE, OutlierPipeline

BACKENDS = ("dead-reckoning", "factor-graph", "ekf")
SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_run(job: tuple[str, int, float, float, float, tuple[tuple[str, object], ...]]) -> dict:
    """One exploration; the numbers of its result.json that the summary needs."""
    from explorer.sim.run import RawParts, build, result_of
    from ugw_slam.core.config import Config
    from ugw_slam.core.errors import UgwError

    backend, seed, outlier_rate, outliers, max_distance, overrides = job
    cfg = Config().replace(**{"backend.kind": backend, "seed": seed,
                              "simulation.outlier_rate": outlier_rate,
                              "explorer.max_distance": max_distance})
    if overrides:
        cfg = cfg.replace(**dict(overrides))
    t0 = time.perf_counter()
    inf = float("inf")
    replaced = 0
    injected: list[OutlierPipeline] = []

    def with_outliers(raw: RawParts, world: object) -> RawParts:
        injected.append(OutlierPipeline(raw.pipeline, outliers,
                                        np.random.default_rng([seed, 0x0071])))
        return dataclasses.replace(raw, pipeline=injected[-1])

    try:
        run = build(cfg, wrap=with_outliers if outliers > 0 else None)
        data = result_of(run, run.explorer.run()).to_json()
        replaced = injected[0].replaced if injected else 0
    except UgwError as exc:  # counted as a failed run (worst numbers), named in stopped_because
        data = {"coverage": 0.0, "min_edge_distance_m": -inf, "distance_m": 0.0,
                "stopped_because": f"error: {exc}"}
    return {"backend": backend, "seed": seed,
            "ate_rmse_m": data.get("ate_rmse_m", inf),
            "ate_rmse_aligned_m": data.get("ate_rmse_aligned_m", inf),
            "max_corner_error_m": data.get("max_corner_error_m") or inf,
            "max_corner_error_aligned_m": data.get("max_corner_error_aligned_m") or inf,
            "coverage": data["coverage"], "min_edge_distance_m": data["min_edge_distance_m"],
            "stopped_because": data["stopped_because"], "distance_m": data["distance_m"],
            "outliers_injected": replaced, "steps": data.get("steps", 0),
            "wall_s": time.perf_counter() - t0}


def _value(text: str) -> object:
    """A --set value: JSON when it parses (numbers, true/false, null), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _stat(values: list[float], worst_is_min: bool = False) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    worst = v.min() if worst_is_min else v.max()
    return {"mean": round(float(np.mean(v)), 4), "worst": round(float(worst), 4)}


def summary(backend: str, runs: list[dict], outlier_rate: float, outliers: float) -> dict:
    """The JSON line of one backend."""
    stops: dict[str, int] = {}
    for r in runs:
        stops[r["stopped_because"]] = stops.get(r["stopped_because"], 0) + 1
    injected = sum(r["outliers_injected"] for r in runs)
    return {"backend": backend, "outlier_rate": outlier_rate, "outliers": outliers,
            "outliers_injected_share": round(injected / max(1, sum(r["steps"] for r in runs)),
                                             4),
            "runs": len(runs),
            "ate_rmse_m": _stat([r["ate_rmse_m"] for r in runs]),
            "max_corner_error_m": _stat([r["max_corner_error_m"] for r in runs]),
            "coverage": _stat([r["coverage"] for r in runs], worst_is_min=True),
            "min_edge_distance_m": _stat([r["min_edge_distance_m"] for r in runs],
                                         worst_is_min=True),
            "ate_rmse_aligned_m": _stat([r["ate_rmse_aligned_m"] for r in runs]),
            "max_corner_error_aligned_m": _stat([r["max_corner_error_aligned_m"]
                                                 for r in runs]),
            "runs_below_5cm": sum(r["min_edge_distance_m"] < 0.05 for r in runs),
            "stopped_because": stops,
            "distance_m": _stat([r["distance_m"] for r in runs]),
            "wall_s_per_run": round(float(np.mean([r["wall_s"] for r in runs])), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--outlier-rate", type=float, default=0.0,
                    help="share of records with a spurious echo (simulation.outlier_rate)")
    ap.add_argument("--outliers", type=float, default=0.0,
                    help="share of detected first (and, drawn apart, second) echoes "
                         f"replaced by uniform{OUTLIER_RANGE} m")
    ap.add_argument("--backends", default=",".join(BACKENDS),
                    help="comma-separated subset of " + ", ".join(BACKENDS))
    ap.add_argument("--max-distance", type=float, default=30.0,
                    help="explorer.max_distance [m] (default as ugw explore)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a config value in every run (repeatable)")
    ap.add_argument("--per-run", action="store_true",
                    help="also print every run's numbers (one JSON line each) on stderr")
    args = ap.parse_args()
    backends = [b for b in args.backends.split(",") if b]
    unknown = sorted(set(backends) - set(BACKENDS))
    if unknown or args.runs < 1 or args.workers < 1 or not 0.0 <= args.outliers <= 1.0:
        ap.error(f"need runs ≥ 1, workers ≥ 1, 0 ≤ outliers ≤ 1 and backends from {BACKENDS}; "
                 f"got {unknown}")
    if any("=" not in o for o in args.set):
        ap.error(f"--set needs SECTION.KEY=VALUE, got {args.set}")
    overrides = tuple((k, _value(v)) for k, v in (o.split("=", 1) for o in args.set))
    from ugw_slam.core.config import Config
    from ugw_slam.core.errors import UgwError

    try:  # a bad key or value is named here, not in a worker's traceback
        Config().replace(**dict(overrides))
    except UgwError as exc:
        ap.error(f"--set: {exc}")
    jobs = [(b, args.seed + k, args.outlier_rate, args.outliers, args.max_distance, overrides)
            for b in backends for k in range(args.runs)]
    for k in SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")  # inherited by the spawned workers
    with ProcessPoolExecutor(max_workers=args.workers,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(one_run, jobs))
    if args.per_run:
        for r in results:
            print(json.dumps(r), file=sys.stderr)
    for b in backends:
        line = summary(b, [r for r in results if r["backend"] == b], args.outlier_rate,
                       args.outliers)
        if overrides:
            line["set"] = dict(overrides)
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
