"""Recompute time of the propagation model for a search, and of the whole estimate.

Prints one JSON line (milliseconds, medians over --repeats; one core):
- ``unit_curves_cold_ms``: the one Rayleigh–Lamb solve per material (256 f·d nodes up to
  8.2 MHz·mm), which every thickness and velocity scale then reuses;
- ``direct_solve_ms``: for comparison, a direct solve on 256 frequencies for one thickness
  (what a new model cost before the unit curves);
- ``model_ms``: a `PropagationModel` for a new (velocity scale, thickness, transducer,
  attenuation): one spline evaluation and one FFT of the burst;
- ``dictionary_ms``: its unit-norm dictionary and Gram matrix (a new `SensingPipeline`);
- ``focus_eval_ms``: one evaluation of the focusing objective J(d) of the thickness search;
- ``calibrate_ms``: `calibrate` on the dataset's tracked records (default: the shipped
  sample), after one warm-up.

    python scripts/bench_propagation.py [DATASET.h5] [--repeats 5]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.core.geometry import sensor_position  # noqa: E402
from ugw_slam.estimation import propagation_fits as fits  # noqa: E402
from ugw_slam.estimation.calibration import calibrate  # noqa: E402
from ugw_slam.io.dataset import read_dataset  # noqa: E402
from ugw_slam.offline import dataset_config  # noqa: E402
from ugw_slam.physics import dispersion  # noqa: E402
from ugw_slam.physics.excitation import tone_burst  # noqa: E402
from ugw_slam.physics.material import Material  # noqa: E402
from ugw_slam.physics.propagation import PropagationModel  # noqa: E402
from ugw_slam.sensing.echo import Correlator  # noqa: E402
from ugw_slam.sensing.pipeline import SensingPipeline, r_grid_from_config  # noqa: E402

SAMPLE = (Path(__file__).resolve().parents[1] / "datasets" / "sample_lawnmower"
          / "sample_lawnmower.h5")


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return round(1e3 * float(np.median(times)), 2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", nargs="?", type=Path, default=SAMPLE)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    ds = read_dataset(args.dataset)
    cfg = dataset_config(ds, Config())
    material = Material.from_config(cfg.material)
    fs, fc = cfg.signal.sampling_rate, cfg.signal.center_frequency
    n = int(round(cfg.signal.record_duration * fs))
    burst = tone_burst(fc, cfg.signal.cycles, fs)
    rng = np.random.default_rng(0)

    def cold() -> None:
        dispersion._UNIT.clear()
        dispersion._CACHE.clear()
        dispersion.unit_curves(material)

    def direct() -> None:
        dispersion._CACHE.clear()
        dispersion.lamb_curves(material, rng.uniform(0.005, 0.007),
                               np.linspace(5e3, fs / 2, 256))

    def new_model() -> PropagationModel:
        return PropagationModel(material, rng.uniform(0.005, 0.007), fs, n, burst,
                                velocity_scale=rng.uniform(0.92, 1.08), center_frequency=fc,
                                transducer_center_shift=rng.uniform(-0.1, 0.1),
                                transducer_bandwidth=0.6, attenuation_db_per_m=3.0)

    r = r_grid_from_config(cfg)

    def dictionary() -> None:
        Correlator(r, new_model().dictionary(r))

    rows = np.flatnonzero(np.isfinite(ds.pose).all(axis=1))
    xy = sensor_position(ds.pose[rows], np.asarray(ds.meta.sensor_offset))
    signals = ds.signal[rows]
    calibrate(cfg, signals, xy)                       # warm-up: curves, pipelines
    pipe = SensingPipeline.from_config(cfg)
    windowed = np.stack([pipe.prepare(z) for z in signals])
    obs = pipe.process_batch(signals)
    theta0, lines = fits.initial_lines(xy, obs, cfg)
    scale = fits.fit_scale(xy, fits.heard(obs), theta0, lines, fits.blind_range(cfg))
    focus = fits.focus_data(pipe.model, windowed, scale.distances(xy),
                            cfg.sensing.crosstalk_window_end)
    print(json.dumps({
        "unit_curves_cold_ms": median_ms(cold, args.repeats),
        "direct_solve_ms": median_ms(direct, args.repeats),
        "model_ms": median_ms(new_model, 5 * args.repeats),
        "dictionary_ms": median_ms(dictionary, args.repeats),
        "focus_eval_ms": median_ms(lambda: focus.curve(rng.uniform(0.005, 0.007), 1.0),
                                   5 * args.repeats),
        "calibrate_ms": median_ms(lambda: calibrate(cfg, signals, xy), args.repeats),
        "n_records": len(rows), "n_samples": n, "sampling_rate": fs,
        "dataset": str(args.dataset)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
