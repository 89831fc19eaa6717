"""Median milliseconds per measurement of the simulator and of each detector, on one core.

detect_ms covers validation, crosstalk window, correlation (eq. 3.1), envelope (eq. 3.2)
and first-echo detection at the default r grid. Prints one JSON line:
{"simulate_ms", "detect_ms": {name: ms}, "default_detector", ...}; the *_cpu_ms fields
are the same medians in thread CPU time, which a busy shared machine inflates less;
stage_ms splits detect_ms into prepare (validation, clipping check, window), correlation,
envelope and each detector; load_1min is the machine's load average when it finished.

    python scripts/bench_sensing.py [--repeats 300] [--fs 500e3]
"""

from __future__ import annotations

import os

# One core: BLAS threads contend badly on a shared machine (set before numpy loads).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.sensing.echo import envelope  # noqa: E402
from ugw_slam.sensing.pipeline import DETECTORS, SensingPipeline  # noqa: E402
from ugw_slam.simulation.simulator import PulseEchoSimulator  # noqa: E402


def _median_ms(fn, items: list, clock=time.perf_counter) -> float:
    times = []
    for item in items:
        t0 = clock()
        fn(item)
        times.append(clock() - t0)
    return 1e3 * float(np.median(times))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--fs", type=float, default=None, help="sampling rate [Hz]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    config = Config()
    if args.fs is not None:
        config = config.replace(**{"signal.sampling_rate": args.fs})
    rng = np.random.default_rng(args.seed)
    sim = PulseEchoSimulator.from_config(config)
    pipes = {name: SensingPipeline.from_config(config, detector=name) for name in DETECTORS}
    m = 0.15
    xy = np.column_stack([rng.uniform(m, config.plate.width - m, args.repeats),
                          rng.uniform(m, config.plate.height - m, args.repeats)])
    sim.measure(xy[0], rng)                                   # warm-up
    simulate_ms = _median_ms(lambda p: sim.measure(p, rng), list(xy))
    signals = [sim.measure(p, rng) for p in xy]
    detect_ms, detect_cpu_ms = {}, {}
    for name, pipe in pipes.items():
        pipe.process(signals[0])
        detect_ms[name] = _median_ms(pipe.process, signals)
        detect_cpu_ms[name] = _median_ms(pipe.process, signals, time.thread_time)
    simulate_cpu_ms = _median_ms(lambda p: sim.measure(p, rng), list(xy), time.thread_time)
    pipe = pipes[config.sensing.detector]
    prepared = [pipe.prepare(z) for z in signals]
    corrs = [pipe.correlator.correlation(z) for z in prepared]
    envs = [envelope(c) for c in corrs]
    stage_ms = {"prepare": _median_ms(pipe.prepare, signals),
                "correlation": _median_ms(pipe.correlator.correlation, prepared),
                "envelope": _median_ms(envelope, corrs)}
    for name, p in pipes.items():
        stage_ms[f"detect_{name}"] = _median_ms(
            lambda k, p=p: p.detector.detect(corrs[k], envs[k], p.noise_floor),
            list(range(len(signals))))
    print(json.dumps({"simulate_ms": simulate_ms, "detect_ms": detect_ms,
                      "default_detector": config.sensing.detector,
                      "simulate_cpu_ms": simulate_cpu_ms, "detect_cpu_ms": detect_cpu_ms,
                      "sampling_rate": config.signal.sampling_rate,
                      "n_samples": pipe.n_samples, "r_points": len(pipe.r_grid),
                      "r_step_m": float(pipe.r_grid[1] - pipe.r_grid[0]),
                      "r_max_m": float(pipe.r_grid[-1]), "stage_ms": stage_ms,
                      "load_1min": os.getloadavg()[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
