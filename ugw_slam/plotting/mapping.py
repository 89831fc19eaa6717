"""Figures of the mapping layer: the beamforming map with the chosen lines (like Figs. 3.3b
and 3.5) and a grid with the estimated and true plate, the path and the echo circle (like
Fig. 3.7). Every function draws on the matplotlib `ax` it is given (adding its colorbar to
`ax.figure`, its legend beside the data); none is imported by the algorithms.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.image import AxesImage
from matplotlib.patches import Circle, Patch, Polygon
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.rectangle import RectangleEstimate

#: colour of the beamforming map's cells with L = 0 (no vote, or masked)
ZERO_GREY = "0.82"


def _zero_band_note(filtered: bool, blind_range: float | None) -> str:
    """What the grey (L = 0) cells of the beamforming map are."""
    if not filtered:
        return "L = 0: no measurement votes here\n(lines behind every sensor position)"
    note = ("L̂ = 0: lines through the area already\nknown in-plate, or behind the sensor "
            "path,\ncannot be an edge (mask F, eq. 3.11, or Q̂,\neq. 4.5)")
    if blind_range is not None:
        note += (f";\nthe band includes the {100 * blind_range:.0f} cm blind range in\n"
                 "front of the path, where the crosstalk\nwindow hides every echo")
    return note


def plot_beamforming_map(ax: Axes, bmap: BeamformingMap,
                         values: NDArray[np.floating] | None = None,
                         estimate: RectangleEstimate | None = None,
                         r_limits: tuple[float, float] | None = None,
                         blind_range: float | None = None) -> AxesImage:
    """L(r, θ) (or a filtered L̂ passed as `values`) against θ [deg] and world-frame r [m],
    with the four chosen lines of the estimate as red squares (Fig. 3.3b). A colorbar gives
    L; the legend, right of the map, explains the grey band of zeros (naming the sensing
    blind range [m] when given) and the white area outside the map's r range."""
    v = np.asarray(bmap.values if values is None else values, dtype=float)
    # world-frame r of each row differs by c·n(θ): resample every row on a common r axis
    r_world = bmap.line_r()
    lo, hi = r_limits or (float(r_world.min()), float(r_world.max()))
    axis = np.arange(lo, hi, bmap.r_step)
    img = np.stack([np.interp(axis, r_world[k], v[k], left=np.nan, right=np.nan)
                    for k in range(bmap.n_theta)], axis=1)
    cmap = colormaps["viridis"].with_extremes(under=ZERO_GREY, bad="white")
    top = float(np.nanmax(img, initial=0.0)) or 1.0
    shown = np.where(img > 0.0, img, np.where(np.isnan(img), np.nan, -1.0))  # 0 → under
    im = ax.imshow(shown, origin="lower", aspect="auto", cmap=cmap, vmin=0.0, vmax=top,
                   extent=(0.0, 360.0, lo, hi), interpolation="nearest")
    name = "L(r, θ)" if values is None else "L̂(r, θ)"
    ax.figure.colorbar(im, ax=ax, location="bottom", shrink=0.8,
                       label=f"{name} [a.u.]: sum of the echo envelopes z(r) voting for a line")
    handles: list = []
    if estimate is not None:
        th = np.rad2deg(np.mod(estimate.theta, 2 * np.pi))
        handles += ax.plot(th, estimate.r, "s", mfc="none", mec="red", ms=10, mew=2,
                           label="M̂ lines (the estimate's sides)")
    handles += [Patch(fc=ZERO_GREY, ec="0.5", label=_zero_band_note(values is not None,
                                                                    blind_range)),
                Patch(fc="white", ec="0.5", label="outside the map's r range")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
              fontsize="small")
    ax.set_xlabel("θ [deg]")
    ax.set_ylabel("r [m]")
    ax.set_title(f"beamforming map {name}")
    return im


def _plate_patch(plate: Plate, label: str, **style: object) -> Polygon:
    return Polygon(plate.corners, closed=True, fill=False, label=label, **style)


def plot_grid(ax: Axes, values: NDArray[np.floating], spec: GridSpec, *,
              plate_true: Plate | None = None, estimate: RectangleEstimate | None = None,
              path: ArrayLike | None = None, echo: float | None = None,
              frontiers: ArrayLike | None = None, valid: ArrayLike | None = None,
              title: str = "grid") -> AxesImage:
    """Grid values (0 in-plate, 0.5 unknown, 1 outside; colorbar below) with the true plate
    (wide black) under the estimate (dashed red), the sensor path (blue, dashed), the current
    sensor and its echo circle (green), and optionally frontier points, valid in red and
    invalid in black (Fig. 3.7); the legend sits right of the grid."""
    im = ax.imshow(np.asarray(values), origin="lower", extent=spec.extent, cmap="gray_r",
                   vmin=0.0, vmax=1.0, interpolation="nearest")
    bar = ax.figure.colorbar(im, ax=ax, location="bottom", shrink=0.8,
                             label="grid value: P(cell outside the plate)")
    bar.set_ticks([0.0, 0.5, 1.0], labels=["0 in-plate", "0.5 unknown", "1 outside"])
    if plate_true is not None:
        ax.add_patch(_plate_patch(plate_true, "true plate", ec="black", lw=3.5, zorder=3))
    if estimate is not None:
        ax.add_patch(_plate_patch(estimate.plate, "estimate", ec="red", lw=1.5, ls="--",
                                  zorder=4))
    if path is not None:
        pts = np.asarray(path, dtype=float).reshape(-1, 2)
        ax.plot(pts[:, 0], pts[:, 1], "--", color="tab:blue", lw=1, label="path")
        ax.plot(pts[-1, 0], pts[-1, 1], "o", color="tab:blue", ms=6, label="sensor")
        if echo is not None:
            ax.add_patch(Circle(pts[-1], echo, fill=False, ec="tab:green", lw=1.5,
                                label="first echo"))
    if frontiers is not None:
        f = np.asarray(frontiers, dtype=float).reshape(-1, 2)
        ok = np.ones(len(f), bool) if valid is None else np.asarray(valid, bool)
        ax.plot(f[ok, 0], f[ok, 1], ".", color="red", ms=4, label="valid frontier")
        ax.plot(f[~ok, 0], f[~ok, 1], ".", color="black", ms=4, label="invalid frontier")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
    return im


def plot_radius_grid(ax: Axes, radius: NDArray[np.floating], spec: GridSpec,
                     rho: float | None = None) -> None:
    """Radius grid R (Fig. 3.7b); uncovered cells blank, the ρ level as a contour."""
    r = np.where(np.isfinite(radius), radius, np.nan)
    im = ax.imshow(r, origin="lower", extent=spec.extent, cmap="magma",
                   interpolation="nearest")
    ax.figure.colorbar(im, ax=ax, label="R [m]")
    if rho is not None and np.isfinite(radius).any():
        x, y = spec.centers()
        ax.contour(x, y, np.nan_to_num(r, nan=np.inf), levels=[rho], colors="cyan")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("radius grid")
