"""`ugw calibrate DATASET.h5`: estimate the propagation model of a recorded run.

The model (velocity scale, thickness, transducer centre and bandwidth, attenuation) comes
with standard errors from the records and the tracked positions
(`ugw_slam.estimation.calibration`); `calibration.toml` holds it as a [propagation] table
that `--config` accepts (`ugw process DATASET.h5 --config calibration.toml` then uses it as
it is).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from explorer.cli.common import write_result
from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError

NAME = "calibrate"
HELP = ("estimate the propagation model (velocities, thickness, transducer, attenuation) of a "
        "recorded dataset, with uncertainties, as a TOML for --config")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET.h5",
                        help="recorded or simulated dataset (format v1) with tracker poses")
    parser.add_argument("--no-figures", action="store_true", help="skip calibration.png")


def _figure(cal: Any, out: Path) -> str:
    """calibration.png: the four fits, each against what it was fitted to."""
    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 8), layout="constrained")
    (b, a), (c, d) = fig.subplots(2, 2)
    first, last = cal.scale, cal.final_scale
    fits = [(first, "stated model")] + ([] if last is first else [(last, "estimated model")])
    for fit, label in fits:
        a.plot(100 * fit.predicted * fit.scale, 1e3 * (fit.measured - fit.predicted), ".",
               ms=3, label=f"{label}: k = {fit.scale:.4f} ± {fit.scale_sigma:.4f}")
    a.axhline(0.0, color="k", lw=0.8)
    a.set(xlabel="distance to the associated edge, fitted lines [cm]",
          ylabel="echo − fitted line distance / k [mm]", ylim=(-20, 20),
          title="2. distance scale k: echoes against the fitted plate lines")
    a.legend(loc="lower right", fontsize=8)
    tr = cal.transducer

    def db(x: Any) -> Any:
        return 10.0 * np.log10(x)

    b.plot(tr.frequency / 1e3, db(tr.power), ".", ms=2, color="0.6",
           label="mean power of the windowed records")
    b.plot(tr.frequency / 1e3, db(tr.fitted), "C3", label="fit A·|S|²·|H|² + noise")
    b.plot(tr.frequency / 1e3, db(tr.response), "C0--",
           label="transducer |H|²: " + ("flat" if tr.bandwidth is None else
                                        f"shift {tr.center_shift:+.3f}, "
                                        f"−6 dB bandwidth {tr.bandwidth:.2f}"))
    b.set(xlabel="frequency [kHz]", ylabel="power [dB]", ylim=(-45, 5),
          title="1. transducer response from the record spectra")
    b.legend(fontsize=8, loc="lower center")
    grid, values = cal.thickness_curve
    p = cal.params
    c.plot(1e3 * grid, values, "o-", ms=4, label="J on the coarse grid")
    kept = "thickness" in cal.kept
    c.axvline(1e3 * cal.thickness_fit, color="C3",
              label=f"maximum {1e3 * cal.thickness_fit:.3f} ± "
                    f"{1e3 * cal.sigmas['thickness']:.3f} mm"
                    + (" (within 2σ: stated kept)" if kept else ""))
    c.axvline(1e3 * cal.config.plate.thickness, color="k", ls="--", label="stated")
    c.set(xlabel="thickness [mm] (velocity scale tied to the measured A0 group velocity)",
          ylabel="focusing J / max J", title="3. thickness: focusing of the A0 and S0 echoes")
    c.legend(fontsize=8)
    rows = [("velocity scale", p.velocity_scale, cal.sigmas["velocity_scale"], "", 4),
            ("thickness", 1e3 * p.thickness, 1e3 * cal.sigmas["thickness"], "mm", 3),
            ("transducer shift", p.transducer_center_shift,
             cal.sigmas["transducer_center_shift"], "", 3),
            ("transducer −6 dB bandwidth", p.transducer_bandwidth,
             cal.sigmas["transducer_bandwidth"], "", 3),
            ("attenuation", p.attenuation_db_per_m, cal.sigmas["attenuation_db_per_m"],
             "dB/m", 2),
            ("A0 group velocity at f_c", cal.a0_group_velocity, cal.a0_group_velocity_sigma,
             "m/s", 0)]
    d.axis("off")
    text = ["4. the estimate (± standard error; 'kept': within 2σ of the stated value)", ""]
    for name, value, sigma, unit, digits in rows:
        v = "flat" if value is None else f"{value:.{digits}f}"
        s = "" if sigma is None or not np.isfinite(sigma) else f" ± {sigma:.{digits}f}"
        text.append(f"{name:28s} {v}{s} {unit}")
    text += ["", f"kept: {', '.join(cal.kept) or 'none'}; records sensed {cal.passes}×, "
                 f"{len(first.measured)} echoes"]
    d.text(0.0, 1.0, "\n".join(text), va="top", family="monospace", fontsize=10)
    fig.savefig(out / "calibration.png", dpi=110)
    return "calibration.png"


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from ugw_slam.estimation.calibration import propagation_json
    from ugw_slam.io.dataset import read_dataset
    from ugw_slam.offline import calibrate_dataset, dataset_config

    ds = read_dataset(args.dataset)
    if len(ds) == 0:
        raise UgwError(f"{ds.path}: no measurements")
    cfg = dataset_config(ds, config)
    cal, why = calibrate_dataset(ds, cfg)
    if cal is None:
        raise UgwError(f"{ds.path}: the propagation model cannot be estimated ({why})")
    cal.config.write(out / "config.toml")   # the dataset's attributes and the estimate
    (out / "calibration.toml").write_text(cal.toml(), encoding="utf-8")
    files = ["config.toml", "calibration.toml"]
    if not args.no_figures:
        files.append(_figure(cal, out))
    data = {"dataset": str(args.dataset), "n_measurements": len(ds),
            "propagation": propagation_json(cal.config, cal), "files": files}
    write_result(out / "result.json", data)
    p = data["propagation"]
    print(f"ugw calibrate: A0 group velocity {p['a0_group_velocity_m_s']:.0f} ± "
          f"{p['a0_group_velocity_sigma_m_s']:.0f} m/s at "
          f"{p['center_frequency_hz'] / 1e3:g} kHz (stated "
          f"{p['stated_a0_group_velocity_m_s']:.0f}); velocity scale "
          f"{p['velocity_scale']:.4f}, thickness {1e3 * p['thickness_m']:.3f} mm; "
          f"{out / 'calibration.toml'} for --config")
    return 0
