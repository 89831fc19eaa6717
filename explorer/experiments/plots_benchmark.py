"""Benchmark figures (Fig. 3.11 / 4.2 of the thesis): coverage against travelled distance.

Plotting only (matplotlib, `ax` first); never imported by the algorithms.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from explorer.experiments.metrics import CoverageBands
from explorer.experiments.oracle import OracleResult

#: one colour per strategy, the thesis' "with prior" in green as in Fig. 3.11
COLORS = {"proposed": "tab:blue", "prior": "tab:green", "closest": "tab:orange",
          "random": "tab:red"}


def plot_coverage_bands(ax: Any, bands: Mapping[str, CoverageBands],
                        oracle: Mapping[float, OracleResult] | None = None,
                        max_distance: float | None = None) -> Any:
    """Mean coverage per strategy with its quantile band; the bound c_X as black markers.

    max_distance: right end of the distance axis (default: 10 % past the distance where
    the slowest mean curve reaches 85 % coverage, or within 1 % of its final value).
    """
    for k, (name, b) in enumerate(bands.items()):
        color = COLORS.get(name, f"C{(k + 4) % 10}")
        lo, hi = b.quantiles
        ax.fill_between(b.distance_m, 100 * b.low, 100 * b.high, color=color, alpha=0.2,
                        linewidth=0, step="post")
        ax.step(b.distance_m, 100 * b.mean, where="post", color=color,
                label=f"{name} (mean, {100 * lo:.0f}–{100 * hi:.0f} % band)")
    points = sorted((o.distance_m, 100 * o.target) for o in (oracle or {}).values()
                    if o.distance_m is not None)
    if points:
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, ys, "k*", markersize=10, label="oracle (shortest path to X %)")
    ax.set_xlabel("travelled distance [m]")
    ax.set_ylabel("coverage [%]")
    ax.set_ylim(0, 100)
    if max_distance is None:
        ends = [b.distance_m[int(np.argmax(b.mean >= min(0.85, b.mean[-1] - 0.01)))]
                for b in bands.values()]
        max_distance = 1.1 * max(ends, default=1.0) if max(ends, default=0.0) > 0 else None
    ax.set_xlim(0, max_distance)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    return ax
