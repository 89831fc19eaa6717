"""`ugw simulate-dataset`: a format-v1 dataset from the simulator (lawn-mower or exploration
path, tracker noise, odometry drift, optional model mismatch)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from explorer.cli.common import plate_overrides, write_result
from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError

NAME = "simulate-dataset"
HELP = ("write a simulated format-v1 dataset (lawn-mower or exploration path) with tracker "
        "noise, odometry drift and optional model mismatch")
DESCRIPTION = (HELP + ". The dataset FILE is --dataset FILE.h5 (default OUT/dataset.h5); "
               "--out DIR, as for every subcommand, is the directory for config.toml and "
               "result.json.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = DESCRIPTION
    parser.add_argument("--path", default="lawnmower", choices=("lawnmower", "explore"),
                        help="lawnmower: boustrophedon rows on --plate; explore: the sensor "
                             "path and plate of a `ugw explore` run (--explore-result)")
    parser.add_argument("--explore-result", type=Path, default=None,
                        metavar="RUN/result.json",
                        help="explore: result.json of the `ugw explore` run to record")
    parser.add_argument("--dataset", type=Path, default=None, metavar="FILE.h5",
                        help="dataset file to write (default: OUT/dataset.h5)")
    parser.add_argument("--plate", default=None, metavar="WxH[:angle_deg[:x0,y0]]",
                        help="plate size [m] and pose in the tracker frame (default: [plate])")
    parser.add_argument("--fs", type=float, default=None, metavar="HZ",
                        help="sampling rate [Hz] (default: signal.sampling_rate)")
    parser.add_argument("--snr", type=float, default=None, metavar="DB",
                        help="strongest echo peak over the noise std [dB] (default 20)")
    parser.add_argument("--no-s0", action="store_true",
                        help="simulate A0 only (simulation.s0_weight = 0)")
    parser.add_argument("--velocity-scale", type=float, default=None, metavar="S",
                        help="model mismatch: true/nominal wave velocity (default 1)")
    parser.add_argument("--tracker-noise", type=float, default=None, metavar="MM",
                        help="tracker position std [mm] (default: "
                             "simulation.tracker_position_noise, 2 mm)")
    parser.add_argument("--tracker-dropout", type=float, default=None, metavar="P",
                        help="share of measurements without a tracker pose (default: "
                             "simulation.tracker_dropout_rate, 0)")
    parser.add_argument("--margin", type=float, default=0.2, metavar="M",
                        help="lawnmower: sensor distance kept from the edges [m] (default 0.2)")
    parser.add_argument("--spacing", type=float, default=0.15, metavar="M",
                        help="lawnmower: distance between rows [m] (default 0.15)")
    parser.add_argument("--step", type=float, default=None, metavar="M",
                        help="sensor travel between measurements [m] "
                             "(default: explorer.measure_step, 0.02)")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.plate is not None:
        out.update(plate_overrides(args.plate))
    if args.fs is not None:
        out["signal.sampling_rate"] = args.fs
    if args.snr is not None:
        out["simulation.snr_db"] = args.snr
    if args.no_s0:
        out["simulation.s0_weight"] = 0.0
    if args.velocity_scale is not None:
        out["simulation.velocity_scale"] = args.velocity_scale
    if args.tracker_noise is not None:
        out["simulation.tracker_position_noise"] = args.tracker_noise / 1000.0
    if args.tracker_dropout is not None:
        out["simulation.tracker_dropout_rate"] = args.tracker_dropout
    return out


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from ugw_slam.simulation.dataset import simulate_dataset

    target = args.dataset if args.dataset is not None else out / "dataset.h5"
    if args.dataset is None and out.suffix in (".h5", ".hdf5"):
        raise UgwError(f"--out {out}: --out is the result directory; give the dataset file "
                       f"with --dataset {out}")
    sim = simulate_dataset(config, target, path=args.path, margin=args.margin,
                           spacing=args.spacing, step=args.step,
                           explore_result=args.explore_result, overwrite=args.overwrite)
    write_result(out / "result.json", {
        "dataset": str(target), "path": args.path, "n_measurements": len(sim.true_poses),
        "plate_true": sim.plate.to_json(), "sensor_offset": list(sim.sensor_offset),
        "true_poses": sim.true_poses, "sensor_xy": sim.sensor_xy,
        "lawnmower": {"margin": args.margin, "spacing": args.spacing,
                      "step": args.step if args.step is not None
                      else config.explorer.measure_step},
        "files": ["config.toml", "result.json"]})
    size = target.stat().st_size / 1e6
    print(f"ugw simulate-dataset: {len(sim.true_poses)} measurements along the {args.path} path "
          f"on a {sim.plate.area:.2f} m² plate "
          f"(SNR {config.simulation.snr_db:g} dB) → {target} ({size:.1f} MB)")
    return 0
