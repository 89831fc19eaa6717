"""Offline processing throughput of `process_dataset` (ground-truth backend), on one core.

Processes a dataset (default: the shipped datasets/sample_lawnmower sample) `--repeats`
times after one warm-up run (which builds the propagation model and the dictionary, cached
per configuration) and prints one JSON line:
{"measurements_per_s": wall-clock rate, "measurements_per_cpu_s": thread-CPU rate (a busy
shared machine inflates it less), "sensing_cpu_ms" and "mapping_cpu_ms" per measurement,
"estimate_cpu_ms" once, "n_measurements", "dataset"}.

    python scripts/bench_process.py [DATASET.h5] [--repeats 5] [--grid occupancy]
"""

from __future__ import annotations

import os

# One core: BLAS threads contend badly on a shared machine (set before numpy loads).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.io.dataset import read_dataset  # noqa: E402
from ugw_slam.mapping.mapper import PlateMapper  # noqa: E402
from ugw_slam.offline import process_dataset  # noqa: E402
from ugw_slam.sensing.pipeline import SensingPipeline  # noqa: E402

SAMPLE = (Path(__file__).resolve().parents[1] / "datasets" / "sample_lawnmower"
          / "sample_lawnmower.h5")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", nargs="?", type=Path, default=SAMPLE)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--grid", default="occupancy", choices=("occupancy", "inplate"))
    args = parser.parse_args(argv)

    ds = read_dataset(args.dataset)
    result = process_dataset(ds, Config(), grid=args.grid)  # warm-up: model, dictionary
    wall = cpu = 0.0
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        process_dataset(ds, Config(), grid=args.grid)
        wall += time.perf_counter() - t0
        cpu += time.thread_time() - c0
    rows = result.rows  # measurements with a tracker pose
    n = len(rows) * args.repeats
    pipeline = SensingPipeline.from_config(result.config)
    c0 = time.thread_time()
    observations = pipeline.process_batch(ds.signal[rows], ds.meta.sampling_rate)
    sensing = time.thread_time() - c0
    mapper = PlateMapper(result.config, result.mapper.spec, args.grid)
    c0 = time.thread_time()
    mapper.rebuild(result.sensor_xy, observations)
    mapping = time.thread_time() - c0
    c0 = time.thread_time()
    mapper.estimate()
    estimate = time.thread_time() - c0
    print(json.dumps({
        "measurements_per_s": round(n / wall, 1),
        "measurements_per_cpu_s": round(n / cpu, 1),
        "sensing_cpu_ms": round(1e3 * sensing / len(rows), 3),
        "mapping_cpu_ms": round(1e3 * mapping / len(rows), 3),
        "estimate_cpu_ms": round(1e3 * estimate, 2),
        "n_measurements": len(rows), "grid": args.grid, "dataset": str(args.dataset)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
