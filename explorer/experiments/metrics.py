"""Coverage metrics of exploration runs: c_X, its spread over runs, and quantile bands.

Coverage only changes when a measurement is integrated, so a run's coverage is a step
function of the travelled distance: between two measurements it keeps the value of the
earlier one, and after the run stops it keeps its final value. Consistently with that:
- c_X (`distance_to_coverage`) is the travelled distance of the **first measurement** whose
  coverage reaches X (first sample, no interpolation), as the thesis' tables read it
  (Tables 3.2 and 4.1: "the length of the travelled path at coverage levels of X %");
- `coverage_on_axis` samples each run on a common distance axis by that step rule, and
  `coverage_bands` gives the mean and the 10 % / 90 % quantiles over runs (Figs. 3.11, 4.2).
Statistics of c_X are over the runs that reach X; `CoverageStat.share` says how many did.
The spread is the sample standard deviation (ddof = 1), undefined (NaN) for fewer than 2 runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import UgwError

FloatArray = NDArray[np.float64]


class MetricsError(UgwError, ValueError):
    """A coverage trace or target is malformed (names the field and the value)."""


def _trace(distance: ArrayLike, coverage: ArrayLike) -> tuple[FloatArray, FloatArray]:
    d = np.asarray(distance, dtype=float)
    c = np.asarray(coverage, dtype=float)
    if d.ndim != 1 or c.shape != d.shape or len(d) == 0:
        raise MetricsError(f"trace: distance_m and coverage must be equal-length non-empty 1-D, "
                           f"got shapes {d.shape} and {c.shape}")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(c))):
        raise MetricsError("trace: distance_m and coverage must be finite")
    if np.any(np.diff(d) < 0.0):
        k = int(np.argmax(np.diff(d) < 0.0))
        raise MetricsError(f"trace: distance_m must be non-decreasing, "
                           f"got {d[k]:g} then {d[k + 1]:g} at index {k}")
    return d, c


def _target(target: float) -> float:
    if not (np.isfinite(target) and 0.0 < target <= 1.0):
        raise MetricsError(f"target coverage must be a fraction in (0, 1], got {target!r}")
    return float(target)


def distance_to_coverage(distance: ArrayLike, coverage: ArrayLike,
                         target: float) -> float | None:
    """c_X: travelled distance of the first measurement with coverage ≥ X; None if never."""
    d, c = _trace(distance, coverage)
    reached = np.flatnonzero(c >= _target(target))
    return float(d[reached[0]]) if len(reached) else None


@dataclass(frozen=True)
class CoverageStat:
    """c_X over a set of runs: mean ± std over the runs that reach X, and their share."""

    target: float
    mean: float
    std: float
    n_reached: int
    n_runs: int

    @property
    def share(self) -> float:
        return self.n_reached / self.n_runs if self.n_runs else float("nan")

    def to_json(self) -> dict:
        return {"target": self.target, "mean_m": self.mean, "std_m": self.std,
                "n_reached": self.n_reached, "n_runs": self.n_runs, "share": self.share}


def coverage_statistics(traces: Sequence[tuple[ArrayLike, ArrayLike]],
                        target: float) -> CoverageStat:
    """Mean ± sample std of c_X over the (distance, coverage) traces that reach X."""
    values = [distance_to_coverage(d, c, target) for d, c in traces]
    reached = np.array([v for v in values if v is not None], dtype=float)
    mean = float(reached.mean()) if len(reached) else float("nan")
    std = float(reached.std(ddof=1)) if len(reached) >= 2 else float("nan")
    return CoverageStat(target=_target(target), mean=mean, std=std, n_reached=len(reached),
                        n_runs=len(values))


def coverage_on_axis(distance: ArrayLike, coverage: ArrayLike, axis: ArrayLike) -> FloatArray:
    """Coverage of the last measurement at or before each axis distance (0 before the first)."""
    d, c = _trace(distance, coverage)
    a = np.asarray(axis, dtype=float)
    k = np.searchsorted(d, a, side="right") - 1
    return np.where(k >= 0, c[np.clip(k, 0, None)], 0.0)


def common_distance_axis(traces: Sequence[tuple[ArrayLike, ArrayLike]],
                         step: float = 0.02) -> FloatArray:
    """0, step, … to the first multiple of step at or past the longest run's end."""
    if not step > 0.0:
        raise MetricsError(f"distance axis step must be > 0, got {step!r}")
    longest = max((float(_trace(d, c)[0][-1]) for d, c in traces), default=0.0)
    return step * np.arange(int(np.ceil(longest / step - 1e-9)) + 1)


@dataclass(frozen=True)
class CoverageBands:
    """Mean and quantile bands of coverage over `n_runs` runs on a common distance axis."""

    distance_m: FloatArray
    mean: FloatArray
    low: FloatArray
    high: FloatArray
    quantiles: tuple[float, float]
    n_runs: int

    def to_json(self) -> dict:
        """Coverages rounded to 1e-5 (a tenth of a 1 cm cell of the default plate)."""
        return {"distance_m": np.round(self.distance_m, 6).tolist(),
                "mean": np.round(self.mean, 5).tolist(), "low": np.round(self.low, 5).tolist(),
                "high": np.round(self.high, 5).tolist(), "quantiles": list(self.quantiles),
                "n_runs": self.n_runs}


def coverage_bands(traces: Sequence[tuple[ArrayLike, ArrayLike]], axis: ArrayLike,
                   quantiles: tuple[float, float] = (0.1, 0.9)) -> CoverageBands:
    """Mean coverage and its (low, high) quantiles across runs at each axis distance."""
    if not traces:
        raise MetricsError("coverage bands: need at least one run")
    lo, hi = quantiles
    if not 0.0 <= lo <= hi <= 1.0:
        raise MetricsError(f"coverage bands: quantiles must satisfy 0 ≤ low ≤ high ≤ 1, "
                           f"got {quantiles!r}")
    a = np.asarray(axis, dtype=float)
    values = np.stack([coverage_on_axis(d, c, a) for d, c in traces])
    q = np.quantile(values, [lo, hi], axis=0)
    return CoverageBands(distance_m=a, mean=values.mean(axis=0), low=q[0], high=q[1],
                         quantiles=(float(lo), float(hi)), n_runs=len(traces))
