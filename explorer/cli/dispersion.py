"""`ugw dispersion`: A0/S0 phase and group velocity curves of the configured plate."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from explorer.cli.common import write_result
from ugw_slam.core.config import Config

NAME = "dispersion"
HELP = "A0/S0 phase and group velocity curves (Rayleigh–Lamb) as PNG and CSV"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fmax", type=float, default=500e3, metavar="HZ",
                        help="highest frequency [Hz] (default 500e3)")
    parser.add_argument("--points", type=int, default=400, help="frequencies (default 400)")
    parser.add_argument("--thickness", type=float, default=None, metavar="M",
                        help="plate thickness [m] (default: plate.thickness)")


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    return {} if args.thickness is None else {"plate.thickness": args.thickness}


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from matplotlib.figure import Figure

    from ugw_slam.core.errors import ConfigError
    from ugw_slam.physics.dispersion import MODES, lamb_curves
    from ugw_slam.physics.material import Material
    from ugw_slam.plotting.sensing import plot_dispersion

    if not (np.isfinite(args.fmax) and args.fmax > 0.0) or args.points < 2:
        raise ConfigError(f"--fmax must be positive and --points ≥ 2, got {args.fmax}, "
                          f"{args.points}")
    material = Material.from_config(config.material)
    d = config.plate.thickness
    fc = config.signal.center_frequency
    freqs = np.linspace(args.fmax / args.points, args.fmax, args.points)
    curves = lamb_curves(material, d, freqs)
    at_fc = lamb_curves(material, d, [fc])

    columns = [freqs, freqs * d * 1e3 / 1e6]
    header = ["frequency_hz", "fd_mhz_mm"]
    for mode in MODES:
        columns += [curves.phase_velocity[mode], curves.group_velocity[mode]]
        header += [f"{mode}_phase_m_s", f"{mode}_group_m_s"]
    np.savetxt(out / "dispersion.csv", np.column_stack(columns), delimiter=",",
               header=",".join(header), comments="", fmt="%.6g")

    fig = Figure(figsize=(10, 4), layout="constrained")
    ax_p, ax_g = fig.subplots(1, 2)
    plot_dispersion(ax_p, curves, d, "phase", fc)
    plot_dispersion(ax_g, curves, d, "group", fc)
    fig.suptitle(f"Lamb-wave dispersion, {d * 1e3:g} mm plate "
                 f"(E = {material.youngs_modulus / 1e9:g} GPa, ν = {material.poisson_ratio:g}, "
                 f"ρ = {material.density:g} kg/m³)")
    fig.savefig(out / "dispersion.png", dpi=120)

    modes = {m: {"phase_velocity_m_s": float(at_fc.phase_velocity[m][0]),
                 "group_velocity_m_s": float(at_fc.group_velocity[m][0]),
                 "wavenumber_rad_m": float(at_fc.wavenumber[m][0])} for m in MODES}
    ghost = modes["A0"]["group_velocity_m_s"] / modes["S0"]["group_velocity_m_s"]
    write_result(out / "result.json", {
        "thickness_m": d, "center_frequency_hz": fc, "modes": modes,
        "plate_velocity_m_s": material.plate_velocity,
        "rayleigh_velocity_m_s": material.rayleigh_velocity,
        "longitudinal_velocity_m_s": material.longitudinal_velocity,
        "transverse_velocity_m_s": material.transverse_velocity,
        "s0_ghost_ratio": ghost,
        "files": ["dispersion.png", "dispersion.csv"]})
    print(f"ugw dispersion: {d * 1e3:g} mm plate at {fc / 1e3:g} kHz: "
          f"A0 {modes['A0']['phase_velocity_m_s']:.0f}/{modes['A0']['group_velocity_m_s']:.0f} "
          f"m/s, S0 {modes['S0']['phase_velocity_m_s']:.0f}/"
          f"{modes['S0']['group_velocity_m_s']:.0f} m/s (phase/group); "
          f"S0 ghost at {ghost:.2f}·d; curves in {out}")
    return 0
