"""Figures of the sensing core: dispersion curves and the echo-detection figure (Fig. 3.9).

Every function draws on the matplotlib `ax` it is given; none is imported by the algorithms.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from numpy.typing import NDArray

from ugw_slam.physics.dispersion import MODES, DispersionCurves
from ugw_slam.sensing.observation import EchoObservation

MODE_COLORS = {"A0": "tab:blue", "S0": "tab:red"}


def plot_dispersion(ax: Axes, curves: DispersionCurves, thickness: float,
                    quantity: str = "phase", mark_frequency: float | None = None) -> None:
    """Phase or group velocity [m/s] of A0 and S0 against f·d [MHz·mm]."""
    values = curves.phase_velocity if quantity == "phase" else curves.group_velocity
    fd = curves.frequency * thickness * 1e3 / 1e6
    for mode in MODES:
        ax.plot(fd, values[mode], color=MODE_COLORS[mode], label=mode)
    if mark_frequency is not None:
        ax.axvline(mark_frequency * thickness * 1e-3, color="0.5", ls=":", lw=1,
                   label=f"{mark_frequency / 1e3:g} kHz")
    ax.set_xlabel("frequency × thickness [MHz·mm]")
    ax.set_ylabel(f"{quantity} velocity [m/s]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")


def plot_signal(ax: Axes, time: NDArray[np.float64], raw: NDArray[np.float64],
                windowed: NDArray[np.float64] | None = None) -> None:
    """Received record z(t) (Fig. 3.9a), raw and after the crosstalk window."""
    ax.plot(time * 1e3, raw, color="0.7", lw=0.8, label="raw (with crosstalk)")
    if windowed is not None:
        ax.plot(time * 1e3, windowed, color="tab:blue", lw=0.8, label="crosstalk removed")
        lim = 1.2 * float(np.abs(windowed).max()) or 1.0
        ax.set_ylim(-lim, lim)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("z(t)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_echo(ax: Axes, obs: EchoObservation, true_distance: float | None = None) -> None:
    """z'(r) (eq. 3.1), envelope z(r) (eq. 3.2), detected d* (red) and true distance (green)."""
    ax.plot(obs.r_grid, obs.correlation, color="tab:blue", lw=0.8, label="correlation z'(r)")
    ax.plot(obs.r_grid, obs.envelope, color="tab:orange", lw=1.2, label="envelope z(r)")
    if obs.first_echo is not None:
        ax.axvline(obs.first_echo, color="tab:red", lw=1.5,
                   label=f"detected d* = {100 * obs.first_echo:.1f} cm")
    if true_distance is not None:
        ax.axvline(true_distance, color="tab:green", lw=1.5, ls="--",
                   label=f"true nearest edge {100 * true_distance:.1f} cm")
    ax.set_xlabel("distance r [m]")
    ax.set_ylabel("z'(r), z(r)")
    ax.set_xlim(0.0, float(obs.r_grid[-1]))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
