"""Rectangle-estimate accuracy on two lawn-mower paths with simulated echoes.

Signals come from the PulseEchoSimulator (second-order echoes, S0, noise,
crosstalk as configured) and go through SensingPipeline; the PlateMapper (occupancy grid
and mask F by default) estimates the plate. Sensor positions stay ≥ 20 cm from the edges.
Prints one JSON line per plate:
{"plate": "WxH:angle:x0,y0", "max_corner_error_m": …, "angle_error_deg": …}.

    python scripts/mapping_accuracy.py --seed 0

A model mismatch is the [simulation] truth keys (velocity_scale, thickness,
transducer_center_shift, transducer_bandwidth, attenuation_db_per_m) through --set or
--config; --calibrate estimates the model from the path's records and the true positions
first (`ugw_slam.estimation.calibration.calibrate`, as `ugw process` does) and adds the
estimate to the line:

    python scripts/mapping_accuracy.py --set simulation.velocity_scale=0.92 --calibrate
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np

from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate, parse_plate_spec, plate_to_world
from ugw_slam.mapping.mapper import PlateMapper, first_layout
from ugw_slam.mapping.rectangle import rectangle_errors

PLATES = ("1.5x2.0:0:0,0", "1.2x0.8:12:0.35,-0.2")


def lawnmower(width: float, height: float, margin: float = 0.2, step: float = 0.1,
              lane: float = 0.2) -> np.ndarray:
    """Boustrophedon path in the plate frame, `margin` from every edge, points `step` apart."""
    xs = np.arange(margin, width - margin + 1e-9, step)
    ys = np.arange(margin, height - margin + 1e-9, lane)
    return np.array([[x, y] for i, y in enumerate(ys) for x in (xs if i % 2 == 0 else xs[::-1])])


def run_plate(spec_str: str, cfg: Config, seed: int, grid: str = "occupancy",
              step: float = 0.1, lane: float = 0.2, figure: Path | None = None,
              calibrate: bool = False) -> dict:
    """Run the lawn-mower path on one plate and return the JSON record (and, with
    `figure`, save the beamforming map and grid figure there as PNG); `calibrate`: sense
    with the model estimated from the records first."""
    from ugw_slam.sensing.pipeline import SensingPipeline
    from ugw_slam.simulation.simulator import PulseEchoSimulator

    w, h, angle, x0, y0 = parse_plate_spec(spec_str)
    plate = Plate.rectangle(w, h, np.deg2rad(angle), (x0, y0))
    path = plate_to_world(lawnmower(w, h, step=step, lane=lane), np.deg2rad(angle), (x0, y0))
    sim = PulseEchoSimulator.from_config(cfg, plate)
    spec = first_layout(path[0], cfg.mapping.cell_size)
    mapper = PlateMapper(cfg, spec, grid)
    rng = np.random.default_rng(seed)
    records = np.stack([sim.measure(p, rng) for p in path])
    extra: dict = {}
    if calibrate:
        from ugw_slam.estimation.calibration import calibrate as estimate
        from ugw_slam.estimation.calibration import propagation_json

        cal = estimate(cfg, records, path)
        observations = cal.observations
        p = propagation_json(cal.config, cal)
        extra = {k: p[k] for k in ("a0_group_velocity_m_s", "a0_group_velocity_sigma_m_s",
                                   "velocity_scale", "thickness_m",
                                   "transducer_center_shift", "transducer_bandwidth",
                                   "attenuation_db_per_m")}
    else:
        observations = SensingPipeline.from_config(cfg).process_batch(records)
    for p, obs in zip(path, observations, strict=True):
        mapper.update(p, obs)
    est = mapper.estimate()
    assert est is not None
    err, ang = rectangle_errors(est, plate)
    if figure is not None:
        save_figure(figure, mapper, plate, path)
    return {"plate": spec_str, "max_corner_error_m": round(err, 5),
            "angle_error_deg": round(ang, 4), "grid": grid, "measurements": len(path),
            **extra}


def save_figure(out: Path, mapper: PlateMapper, plate: Plate, path: np.ndarray) -> None:
    """Fig. 3.3b/3.5-style map with the chosen lines beside a Fig. 3.7-style grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ugw_slam.plotting.mapping import plot_beamforming_map, plot_grid

    est = mapper.estimate()
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5.5))
    lo = float(min(est.r.min(), 0.0)) - 0.5
    plot_beamforming_map(a, mapper.beamforming, mapper.filtered_map(), est,
                         r_limits=(lo, float(est.r.max()) + 0.5))
    plot_grid(b, mapper.probability, mapper.spec, plate_true=plate, estimate=est, path=path,
              echo=mapper.observations[-1].first_echo, title=f"{mapper.grid_kind} grid")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grid", choices=("occupancy", "inplate"), default="occupancy")
    ap.add_argument("--figures", type=Path, default=None, metavar="DIR",
                    help="also write one PNG per plate into DIR")
    ap.add_argument("--config", type=Path, default=None, help="TOML configuration file")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a config value, e.g. simulation.velocity_scale=0.92")
    ap.add_argument("--calibrate", action="store_true",
                    help="estimate the propagation model from the records first")
    args = ap.parse_args()
    cfg = Config.from_toml(args.config) if args.config else Config()
    for item in args.set:
        key, _, value = item.partition("=")
        cfg = cfg.replace(**{key: tomllib.loads(f"v = {value}")["v"]})
    for k, spec in enumerate(PLATES):
        fig = None if args.figures is None else args.figures / f"mapping_{k}_{args.grid}.png"
        print(json.dumps(run_plate(spec, cfg, args.seed, args.grid, figure=fig,
                                   calibrate=args.calibrate)), flush=True)


if __name__ == "__main__":
    main()
