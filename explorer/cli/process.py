"""`ugw process DATASET.h5`: offline echoes, plate estimate, grids and trajectory of a run."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from explorer.cli.common import write_result
from explorer.cli.options import registered
from ugw_slam.core.config import Config

NAME = "process"
HELP = "offline processing of a recorded dataset: echoes, plate estimate, grids, TUM trajectory"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET.h5",
                        help="recorded or simulated dataset (format v1)")
    parser.add_argument("--backend", default=None, choices=registered("backend"),
                        help="pose backend (default: backend.kind, ground-truth): ground-truth "
                             "uses the tracker poses; the others run on the odometry")
    parser.add_argument("--grid", default=None, choices=registered("grid"),
                        help="grid kind (default: explorer.grid, occupancy)")
    parser.add_argument("--no-tracker", action="store_true",
                        help="SLAM backends: use the tracker only for the start pose, not as "
                             "priors on every pose")
    parser.add_argument("--no-calibrate", action="store_true",
                        help="keep the stated propagation model (default: estimate it from "
                             "the records and tracked positions first, as ugw calibrate)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.backend is not None:
        out["backend.kind"] = args.backend
    if args.grid is not None:
        out["explorer.grid"] = args.grid
    if args.no_calibrate:
        out["propagation.calibrate"] = False
    return out


def _figures(result: Any, out: Path) -> list[str]:
    from matplotlib.figure import Figure

    from explorer.planning.planner import blind_range
    from ugw_slam.plotting.mapping import plot_beamforming_map, plot_grid

    mapper = result.mapper
    fig = Figure(figsize=(7, 6), layout="constrained")
    plot_grid(fig.subplots(), mapper.probability, mapper.spec, plate_true=result.plate_true,
              estimate=result.estimate, path=result.sensor_xy,
              title=f"{result.grid} grid, backend {result.backend}")
    fig.savefig(out / "grid.png", dpi=110)
    fig = Figure(figsize=(8, 5), layout="constrained")
    plot_beamforming_map(fig.subplots(), mapper.beamforming, values=mapper.filtered_map(),
                         estimate=result.estimate, blind_range=blind_range(result.config))
    fig.savefig(out / "beamforming.png", dpi=110)
    return ["grid.png", "beamforming.png"]


def model_line(p: dict[str, Any]) -> str:
    """'A0 group velocity 2802 ± 5 m/s at 100 kHz (stated 3043), ...' of a result's
    `propagation` object."""
    at = (f"at {p['center_frequency_hz'] / 1e3:g} kHz "
          f"(stated {p['stated_a0_group_velocity_m_s']:.0f})")
    if not p["calibrated"]:
        why = f" (not estimated: {p['skipped_because']})" if p["skipped_because"] else ""
        return (f"propagation model as configured{why}, A0 group velocity "
                f"{p['a0_group_velocity_m_s']:.0f} m/s {at}")
    return (f"estimated A0 group velocity {p['a0_group_velocity_m_s']:.0f} ± "
            f"{p['a0_group_velocity_sigma_m_s']:.0f} m/s {at}, thickness "
            f"{1e3 * p['thickness_m']:.2f} mm")


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from ugw_slam.evaluation.trajectory import write_tum
    from ugw_slam.offline import process_dataset

    result = process_dataset(args.dataset, config, backend=config.backend.kind,
                             grid=config.explorer.grid, tracker_priors=not args.no_tracker)
    result.config.write(out / "config.toml")  # with the dataset's signal and material
    write_tum(out / "trajectory.tum", result.times, result.trajectory)
    files = ["config.toml", "trajectory.tum"]
    if not args.no_figures:
        files += _figures(result, out)
    data = {"dataset": str(args.dataset), **result.to_json(), "files": files}
    write_result(out / "result.json", data)
    est = result.plate_estimate
    plate = "no plate estimate" if est is None else (
        "plate corners " + " ".join(f"({x:.3f}, {y:.3f})" for x, y in est.corners) + " m")
    error = ("" if result.corner_error is None
             else f", max corner error {100 * result.corner_error:.2f} cm vs ground truth")
    skipped = f" ({result.n_skipped} skipped without pose)" if result.n_skipped else ""
    print(f"ugw process: {result.n_processed} of {result.n_measurements} measurements"
          f"{skipped}, {result.n_echoes_detected} first echoes, backend {result.backend}; "
          f"{model_line(data['propagation'])}; {plate}{error}; results in {out}")
    return 0
