"""Figures of the fault-injection campaign (`ugw stress`): one row per scenario.

Plotting only (matplotlib, `ax` first); never imported by the algorithms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from explorer.experiments.plots_benchmark import COLORS


def _offsets(n: int) -> np.ndarray:
    return (np.arange(n) - (n - 1) / 2) * (0.6 / max(n, 1))


def _legend_above(ax: Any) -> None:
    """The legend in a row above the axes, off the scenario rows."""
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.01), fontsize=8, borderaxespad=0.0,
              ncol=4)


def plot_min_edge(ax: Any, labels: Sequence[str],
                  edges: Mapping[str, Sequence[Sequence[float]]], margin: float) -> Any:
    """Every run's smallest true sensor-to-edge distance [cm], per scenario (rows) and
    strategy (colours), with the safety margin as a red line and the plate edge at 0; the
    legend sits above the axes."""
    y = np.arange(len(labels))
    for k, (name, per_cell) in enumerate(edges.items()):
        color = COLORS.get(name, f"C{(k + 4) % 10}")
        for i, values in enumerate(per_cell):
            v = np.asarray(values, dtype=float)
            v = v[np.isfinite(v)]
            ax.scatter(100 * v, np.full(v.size, y[i] + _offsets(len(edges))[k]), s=10,
                       color=color, alpha=0.6, label=name if i == 0 else None)
    ax.axvline(100 * margin, color="tab:red", lw=1.0, ls="--",
               label=f"safety margin {100 * margin:g} cm")
    ax.axvline(0.0, color="black", lw=0.8, label="plate edge")
    ax.set_xlim(left=min(0.0, ax.get_xlim()[0]) - 1.0)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlabel("smallest true distance to an edge [cm] (< 0: off the plate)")
    _legend_above(ax)
    ax.grid(axis="x", alpha=0.3)
    return ax


def plot_coverage(ax: Any, labels: Sequence[str],
                  coverage: Mapping[str, Sequence[float | None]]) -> Any:
    """Median final coverage [%] per scenario (rows) and strategy (bars); the legend sits
    above the axes."""
    y = np.arange(len(labels))
    height = 0.6 / max(len(coverage), 1)
    for k, (name, values) in enumerate(coverage.items()):
        v = np.array([np.nan if c is None else 100 * c for c in values])
        ax.barh(y + _offsets(len(coverage))[k], v, height=height, label=name,
                color=COLORS.get(name, f"C{(k + 4) % 10}"))
    ax.set_xlabel("median final coverage [%]")
    ax.set_xlim(0, 100)
    _legend_above(ax)
    ax.grid(axis="x", alpha=0.3)
    return ax
