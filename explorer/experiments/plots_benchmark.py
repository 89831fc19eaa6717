"""Benchmark figures (Fig. 3.11 / 4.2 of the thesis): coverage against travelled distance.

Plotting only (matplotlib, `ax` first); never imported by the algorithms.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from explorer.experiments.metrics import CoverageBands
from explorer.experiments.oracle import OracleResult

#: one colour per strategy in every figure, the thesis' "with prior" in green as in Fig. 3.11
COLORS = {"proposed": "tab:blue", "prior": "tab:green", "closest": "tab:orange",
          "random": "tab:red", "pathgain": "tab:olive"}


#: the zoom inset: shown when the early part (to where every mean curve reaches 85 % or
#: levels off) is shorter than this share of the axis; its box in axes coordinates
ZOOM_SHARE = 0.4
ZOOM_BOX = (0.38, 0.07, 0.58, 0.5)


def _curves(ax: Any, bands: Mapping[str, CoverageBands],
            points: list[tuple[float, float]], *, labels: bool) -> None:
    """Bands, mean curves and oracle stars on `ax` (legend labels when `labels`)."""
    for k, (name, b) in enumerate(bands.items()):
        color = COLORS.get(name, f"C{(k + 4) % 10}")
        ax.fill_between(b.distance_m, 100 * b.low, 100 * b.high, color=color, alpha=0.2,
                        linewidth=0, step="post")
        ax.step(b.distance_m, 100 * b.mean, where="post", color=color,
                label=f"{name} ({b.n_runs} runs)" if labels else None)
    if points:
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, [100 * y for y in ys], "k*", markersize=10,
                label="oracle c" + "/".join(f"{round(100 * y)}" for y in ys) if labels
                else None)
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)


def _name_stars(ax: Any, points: list[tuple[float, float]]) -> None:
    """c70, c80, … beside each star, alternately left and right (close targets)."""
    for k, (x, y) in enumerate(points):
        side = -1 if k % 2 == 0 else 1
        ax.annotate(f"c{round(100 * y)}", (x, 100 * y), xytext=(7 * side, 0),
                    textcoords="offset points", ha="right" if side < 0 else "left",
                    va="center", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                          "alpha": 0.8})


def _zoom_end(bands: Mapping[str, CoverageBands], points: list[tuple[float, float]],
              end: float) -> float | None:
    """Right end of the zoom inset, or None when there is no room or no need for one."""
    early = [b.distance_m[int(np.argmax(b.mean >= min(0.85, b.mean[-1] - 0.01)))]
             for b in bands.values()]
    zoom = 1.1 * max([*early, *(x for x, _ in points)], default=0.0)
    x0, y0, _, height = ZOOM_BOX   # the inset with its tick labels and title
    under = [b.low[b.distance_m >= (x0 - 0.06) * end].min(initial=1.0) for b in bands.values()]
    room = min(under, default=1.0) > y0 + height + 0.08   # no band under the inset
    return zoom if 0.0 < zoom < ZOOM_SHARE * end and room else None


def plot_coverage_bands(ax: Any, bands: Mapping[str, CoverageBands],
                        oracle: Mapping[float, OracleResult] | None = None,
                        max_distance: float | None = None) -> Any:
    """Mean coverage per strategy with its quantile band, labelled with its run count, and
    the bound c_X as black stars named c70, c80, …; the legend sits right of the axes.

    A run's coverage is held at its final value after it stopped (`coverage_on_axis`), so
    every band runs to the end of the longest run, the axis' right end (or max_distance).
    When the curves rise over a short early part and no band lies below, an inset in the
    lower right shows that part enlarged.
    """
    points = sorted((o.distance_m, o.target) for o in (oracle or {}).values()
                    if o.distance_m is not None)
    _curves(ax, bands, points, labels=True)
    ax.set_xlabel("travelled distance [m]")
    ax.set_ylabel("coverage [%]")
    if max_distance is None:
        max_distance = max((float(b.distance_m[-1]) for b in bands.values()), default=0.0)
    ax.set_xlim(0, max_distance if max_distance > 0 else None)
    zoom = _zoom_end(bands, points, max_distance) if max_distance > 0 else None
    if zoom is not None:
        inset = ax.inset_axes(ZOOM_BOX)
        _curves(inset, bands, points, labels=False)
        inset.set_xlim(0, zoom)
        inset.tick_params(labelsize=8)
        inset.set_title(f"first {zoom:.1f} m", fontsize=8, pad=3)
        _name_stars(inset, points)
    else:
        _name_stars(ax, points)
    band = " or ".join(sorted({f"{100 * b.quantiles[0]:.0f}–{100 * b.quantiles[1]:.0f} %"
                               for b in bands.values()}))
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small",
              title=f"mean and {band} band;\nafter a run stops its\ncoverage is held",
              title_fontsize="small", alignment="left")
    return ax
