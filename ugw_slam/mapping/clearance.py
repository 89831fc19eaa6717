"""The clearance bound: what the first echoes alone prove about the distance to the edges.

`ClearanceGrid` keeps the convex hull of the echo disks (a lower bound of the edge distance,
used by the explorer's safe motion) and the 1-Lipschitz upper bound that gates too-long
first echoes; `gate_echoes` replays that gate over a recorded run, so offline processing
drops the same echoes as the exploration loop did.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.geometry import as_points
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the newest disks a later echo may still retract: 5 measurements, 10 cm of travel at the
#: default Δ (a missed nearest echo near a mid-line lasted 4 measurements, proposed seed 39)
PROBATION = 5


class ClearanceGrid:
    """A lower bound of the distance to the nearest edge from the first echoes alone.

    A first echo d*_k at s_k says the open disk B(s_k, d*_k) holds no edge, so (echo not
    overestimated) the disk lies on the plate; the plate is convex, hence it contains the
    convex hull K of all such disks, and the distance from x to the plate's boundary is at
    least its distance to K's boundary:

        c(x) = min_θ (h(θ) − x·n(θ)),   h(θ) = max_k (s_k·n(θ) + d*_k)

    with h the support function of K, kept on `n_theta` directions. Unlike the single-disk
    bound max_k (d*_k − |x − s_k|), it is tight along a straight edge, so the sensor may
    travel parallel to an edge at the margin. The echoes also bound the distance from above,
    e(x) ≤ min_k (d*_k + |x − s_k|); a new echo above that bound at its own position
    contradicts earlier ones and is clipped to it (the lower statement is the safe one).
    Echoes may be overestimated by a few mm (up to ~2 cm near corners, where the crosstalk
    window shapes the nearest echo): each disk is shrunk by `tolerance` before it enters K.
    """

    def __init__(self, spec: GridSpec, n_theta: int = 360, tolerance: float = 0.0,
                 probation: int = PROBATION) -> None:
        self.spec = spec
        self.tolerance = float(tolerance)
        self.probation = int(probation)
        theta = np.arange(n_theta) * (2.0 * np.pi / n_theta)
        self.normals = np.column_stack([np.cos(theta), np.sin(theta)])
        self.support = np.full(n_theta, -np.inf)
        # echo disks (s_k, d*_k) in a buffer that doubles when full; the first `_n` rows are in use
        self._disks = np.empty((64, 3))
        self._n = 0

    def upper_bound(self, point: ArrayLike) -> float:
        """min_k (d*_k + |x − s_k|) at one point (+inf before the first echo)."""
        if not self._n:
            return float("inf")
        p = as_points(point, "point")[0]
        disks = self._disks[:self._n]
        d = np.hypot(disks[:, 0] - p[0], disks[:, 1] - p[1])
        return float(np.min(disks[:, 2] + d))

    def update(self, sensor_xy: ArrayLike, first_echo: float | None) -> int:
        """Fold in one measurement; a missing echo (None) says nothing and is skipped.

        The newest `probation` disks stay on probation: a new echo that shows one of them too
        long for a 1-Lipschitz edge distance, d_k > d + |s − s_k| + 2·tolerance, retracts it
        (a run of too-long echoes that passed the gate, typically a farther edge heard for a
        missed nearest one while the sensor crosses a mid-line, would otherwise widen K
        beyond the plate for good). Returns the number of disks retracted."""
        if first_echo is None or not np.isfinite(first_echo) or first_echo <= 0.0:
            return 0
        s = as_points(sensor_xy, "sensor_xy")[0]
        lo = max(self._n - self.probation, 0)
        recent = self._disks[lo:self._n]
        wrong = recent[:, 2] > (first_echo + np.hypot(recent[:, 0] - s[0], recent[:, 1] - s[1])
                                + 2.0 * self.tolerance)
        retracted = int(np.count_nonzero(wrong))
        if retracted:
            keep = recent[~wrong]
            self._disks[lo:lo + len(keep)] = keep
            self._n = lo + len(keep)
            kept = self._disks[:self._n]
            self.support = (kept[:, :2] @ self.normals.T
                            + (kept[:, 2] - self.tolerance)[:, None]).max(axis=0, initial=-np.inf)
        first_echo = min(float(first_echo), self.upper_bound(s))
        if self._n == len(self._disks):
            self._disks = np.concatenate([self._disks, np.empty_like(self._disks)])
        self._disks[self._n] = (s[0], s[1], first_echo)
        self._n += 1
        np.maximum(self.support, self.normals @ s + (first_echo - self.tolerance),
                   out=self.support)
        return retracted

    def clearance(self, points: ArrayLike) -> FloatArray:
        """c(x) at each point (negative outside K, −inf before the first echo)."""
        p = as_points(points, "points")
        return (self.support[None, :] - p @ self.normals.T).min(axis=1)

    def mask(self, margin: float, within: BoolArray | None = None) -> BoolArray:
        """Cells whose every point has c ≥ margin: centres inside K shrunk by margin + cell/√2,
        a convex polygon filled row by row from its half-planes x·n(θ) ≤ h(θ) − margin'.
        With `within`, only the bounding box of its True cells is filled (the rest is False).
        """
        spec = self.spec
        out = np.zeros(spec.shape, dtype=bool)
        if not self._n:
            return out
        r0, r1, c0, c1 = 0, spec.shape[0], 0, spec.shape[1]
        if within is not None:
            rows, cols = np.flatnonzero(within.any(axis=1)), np.flatnonzero(within.any(axis=0))
            if rows.size == 0:
                return out
            r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        b0 = self.support - (margin + spec.cell / np.sqrt(2.0))
        ys = spec.origin[1] + (np.arange(r0, r1) + 0.5) * spec.cell
        c, sn = self.normals[:, 0], self.normals[:, 1]
        b = b0[None, :] - ys[:, None] * sn[None, :]                     # (ny, n_theta)
        right, left, flat = c > 1e-9, c < -1e-9, np.abs(c) <= 1e-9
        xr = (b[:, right] / c[right]).min(axis=1)
        xl = (b[:, left] / c[left]).max(axis=1)
        rows_ok = (b[:, flat] >= 0.0).all(axis=1) & (xl <= xr)
        if not rows_ok.any():
            return out
        xs = spec.origin[0] + (np.arange(c0, c1) + 0.5) * spec.cell
        block = out[r0:r1, c0:c1]
        block[rows_ok] = ((xs[None, :] >= xl[rows_ok, None])
                          & (xs[None, :] <= xr[rows_ok, None]))
        return out


def admits(clearance: ClearanceGrid, sensor_xy: ArrayLike, first_echo: float | None,
           gate: float) -> bool:
    """The echo gate: a first echo more than `gate` above the upper bound of the earlier ones
    at this position contradicts them (e(s) ≤ d*_k + |s − s_k|) and is dropped."""
    return first_echo is None or first_echo <= clearance.upper_bound(sensor_xy) + gate


def gate_echoes(spec: GridSpec, sensor_xy: ArrayLike, echoes: Sequence[float | None],
                gate: float, tolerance: float) -> list[float | None]:
    """The first echoes of a run in order, with those the gate drops set to None: the same
    decisions as the exploration loop's (`admits`, then `ClearanceGrid.update`)."""
    xy = as_points(sensor_xy, "sensor_xy")
    if len(xy) != len(echoes):
        raise ValueError(f"gate_echoes: {len(xy)} positions but {len(echoes)} echoes")
    clearance = ClearanceGrid(spec, tolerance=tolerance)
    out: list[float | None] = []
    for p, echo in zip(xy, echoes, strict=True):
        kept = echo if admits(clearance, p, echo, gate) else None
        clearance.update(p, kept)
        out.append(kept)
    return out
