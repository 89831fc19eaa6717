"""`ugw echo`: one simulated pulse-echo measurement and its first echo (like Fig. 3.9)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from explorer.cli.common import plate_overrides, write_result
from explorer.cli.options import registered
from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError

NAME = "echo"
HELP = "simulate one pulse-echo record, detect the first echo, plot it like Fig. 3.9"


def parse_position(text: str) -> tuple[float, float]:
    """'X,Y' in metres → (x, y); GeometryError if malformed."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise GeometryError(f"position {text!r}: expected X,Y in metres, e.g. 0.28,0.5") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise GeometryError(f"position {text!r}: must be finite")
    return x, y


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--position", default="0.28,0.5", metavar="X,Y",
                        help="sensor position in the plate frame [m] (default 0.28,0.5)")
    parser.add_argument("--plate", default=None, metavar="WxH[:angle_deg[:x0,y0]]",
                        help="plate size [m] and pose in the world (default: [plate])")
    parser.add_argument("--detector", default=None, choices=registered("detector"),
                        help="first-echo detector (default: sensing.detector)")
    parser.add_argument("--fs", type=float, default=None, metavar="HZ",
                        help="sampling rate [Hz] (default: signal.sampling_rate)")
    parser.add_argument("--snr", type=float, default=None, metavar="DB",
                        help="noise below the strongest echo's peak [dB] (default 20)")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.plate is not None:
        out.update(plate_overrides(args.plate))
    if args.detector is not None:
        out["sensing.detector"] = args.detector
    if args.fs is not None:
        out["signal.sampling_rate"] = args.fs
    if args.snr is not None:
        out["simulation.snr_db"] = args.snr
    return out


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from matplotlib.figure import Figure

    from ugw_slam.core.geometry import plate_to_world
    from ugw_slam.plotting.sensing import plot_echo, plot_signal
    from ugw_slam.sensing.pipeline import DETECTORS, SensingPipeline
    from ugw_slam.simulation.simulator import PulseEchoSimulator

    local = np.array(parse_position(args.position))
    p = config.plate
    sensor = plate_to_world(local, np.deg2rad(p.angle_deg), (p.x0, p.y0))[0]
    sim = PulseEchoSimulator.from_config(config)
    truth = sim.nearest_edge_distance(sensor)
    rng = np.random.default_rng(config.seed)
    raw = sim.measure(sensor, rng)
    detections: dict[str, float | None] = {}
    for name in DETECTORS:
        detections[name] = SensingPipeline.from_config(config, detector=name).process(
            raw).first_echo
    pipe = SensingPipeline.from_config(config)
    obs = pipe.process(raw)

    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_t, ax_r = fig.subplots(2, 1)
    plot_signal(ax_t, sim.model.time, raw, pipe.prepare(raw))
    ax_t.set_title(f"a) received signal at ({local[0]:g}, {local[1]:g}) m on a "
                   f"{p.width:g}×{p.height:g} m plate")
    plot_echo(ax_r, obs, truth)
    ax_r.set_title(f"b) correlation with the propagation model, detector "
                   f"'{config.sensing.detector}'")
    fig.savefig(out / "echo.png", dpi=120)

    first = obs.first_echo
    error = None if first is None else abs(first - truth)
    write_result(out / "result.json", {
        "position_plate": local, "sensor_xy": sensor, "plate": sim.plate.to_json(),
        "sampling_rate": config.signal.sampling_rate, "detector": config.sensing.detector,
        "true_nearest_edge_m": truth, "first_echo_m": first, "error_m": error,
        "detections_m": detections, "files": ["echo.png"]})
    found = "no echo" if first is None else f"{100 * first:.1f} cm (error {100 * error:.1f} cm)"
    print(f"ugw echo: sensor at ({local[0]:g}, {local[1]:g}) m, true nearest edge "
          f"{100 * truth:.1f} cm, first echo ({config.sensing.detector}) {found}; "
          f"figure in {out / 'echo.png'}")
    return 0
