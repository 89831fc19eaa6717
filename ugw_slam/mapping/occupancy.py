"""Occupancy grid of chapter 3: inverse sensor model (eq. 3.7), log-odds Bayes filter
(eqs. 3.8-3.9, Algorithm 1), threshold δ.

Inverse sensor model for a first echo d* seen from p, at a cell at distance d from p:

    p(o | x_t, z_t) = β + (1 − β)·λ·exp(−(d − d*)² / (2σ²))   for 0 ≤ d ≤ d*,
    λ = (0.5 − β) / (1 − β)   so that p(d*) = 0.5;
    cells farther than d* are not updated (p = 0.5, zero log-odds).

The model never exceeds 0.5: the echo does not tell from which direction it came, so no
cell can be declared occupied. Log-odds are clamped to ±clamp so that the map stays able
to change; in-plate (free) cells are those with probability below δ.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.grid import GridSpec, regrid

FloatArray = NDArray[np.float64]


def union_box(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None
              ) -> tuple[int, int, int, int] | None:
    """Bounding box (i0, i1, j0, j1) of two boxes, either of them maybe None."""
    if a is None or b is None:
        return b if a is None else a
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def logit(p: ArrayLike) -> FloatArray:
    p = np.asarray(p, dtype=float)
    return np.log(p / (1.0 - p))


def ism_probability(d: ArrayLike, d_star: float, beta: float, sigma: float) -> FloatArray:
    """Inverse sensor model of eq. 3.7 with λ = (0.5 − β)/(1 − β); 0.5 beyond d*."""
    d = np.asarray(d, dtype=float)
    lam = (0.5 - beta) / (1.0 - beta)
    p = beta + (1.0 - beta) * lam * np.exp(-((d - d_star) ** 2) / (2.0 * sigma**2))
    return np.where(d <= d_star, p, 0.5)


class LogOddsGrid:
    """A grid of clamped log-odds l (eq. 3.8) with value p = 1 − 1/(1 + e^l) (eq. 3.9)."""

    def __init__(self, spec: GridSpec, clamp: float) -> None:
        if not (np.isfinite(clamp) and clamp > 0):
            raise GeometryError(f"log-odds clamp must be positive, got {clamp}")
        self.spec = spec
        self.clamp = float(clamp)
        self.logodds = np.zeros(spec.shape, np.float32)
        self._box: tuple[int, int, int, int] | None = None  # rows/cols ever updated
        #: rows/cols (i0, i1, j0, j1) updated since a reader (the mapper) last set it to None
        self.changed: tuple[int, int, int, int] | None = None

    def reset(self) -> None:
        self.logodds[:] = 0.0
        self._box = self.changed = None

    def regrid(self, spec: GridSpec) -> None:
        """Move onto `spec` (a grown layout of the same lattice); new cells hold 0.5."""
        self.logodds = regrid(self.logodds, self.spec, spec, 0.0)
        if self._box is not None:
            di, dj = self.spec.offset_in(spec)
            i0, i1, j0, j1 = self._box
            self._box = (i0 + di, i1 + di, j0 + dj, j1 + dj)
        self.spec = spec
        self.changed = None      # on a new layout, a reader starts over

    @property
    def touched(self) -> tuple[slice, slice] | None:
        """Bounding box (row and column slices) of every cell updated so far, or None;
        cells outside it still hold 0.5."""
        if self._box is None:
            return None
        i0, i1, j0, j1 = self._box
        return slice(i0, i1), slice(j0, j1)

    @property
    def probability(self) -> FloatArray:
        """Cell values 1 − 1/(1 + exp l) (eq. 3.9): 0 in-plate, 0.5 unknown, 1 outside."""
        return self.probability_in(None)

    def probability_in(self, region: tuple[slice, slice] | None) -> FloatArray:
        """`probability` on the whole grid (None) or on the block `region`."""
        values = self.logodds if region is None else self.logodds[region]
        return 1.0 - 1.0 / (1.0 + np.exp(values.astype(float)))

    def below(self, threshold: float, region: tuple[slice, slice] | None = None
              ) -> NDArray[np.bool_]:
        """Cells whose value is below `threshold` (compared in log-odds, no exp), on the
        whole grid or on the block `region`."""
        values = self.logodds if region is None else self.logodds[region]
        return values < np.float32(logit(threshold))

    def _add(self, rows: slice, cols: slice, delta: NDArray[np.floating]) -> None:
        box = (rows.start, rows.stop, cols.start, cols.stop)
        self._box, self.changed = union_box(self._box, box), union_box(self.changed, box)
        view = self.logodds[rows, cols]
        view += delta
        np.clip(view, -self.clamp, self.clamp, out=view)


def _checked_echo(sensor_xy: ArrayLike, d_star: float) -> tuple[FloatArray, float]:
    p = as_points(sensor_xy, "sensor position")[0]
    d = float(d_star)
    if not (np.isfinite(d) and d >= 0.0):
        raise GeometryError(f"first echo distance must be finite and ≥ 0, got {d_star}")
    return p, d


class OccupancyGrid(LogOddsGrid):
    """Occupancy grid of chapter 3 (Algorithm 1); values are occupancy probabilities."""

    def __init__(self, spec: GridSpec, *, beta: float, sigma: float, clamp: float,
                 delta: float, lut_step: float | None = None) -> None:
        super().__init__(spec, clamp)
        if not (0.0 <= beta < 0.5 and sigma > 0 and 0.0 < delta < 1.0):
            raise GeometryError(f"occupancy grid: need 0 ≤ β < 0.5, σ > 0, 0 < δ < 1; got "
                                f"β={beta}, σ={sigma}, δ={delta}")
        self.beta, self.sigma, self.delta = float(beta), float(sigma), float(delta)
        # log-odds of eq. 3.7 tabulated on u = d* − d ≥ 0; entry 0 is "beyond d*" (no update)
        self._step = float(lut_step or sigma / 64.0)
        u = np.arange(int(np.ceil(8 * sigma / self._step)) + 1) * self._step
        inside = logit(np.maximum(ism_probability(-u, 0.0, self.beta, self.sigma), 1e-9))
        self._lut = np.concatenate([[0.0], inside]).astype(np.float32)

    @property
    def in_plate(self) -> NDArray[np.bool_]:
        """Free (in-plate) cells: occupancy probability below δ (section 3.1.3)."""
        return self.in_plate_in(None)

    def in_plate_in(self, region: tuple[slice, slice] | None) -> NDArray[np.bool_]:
        """`in_plate` on the whole grid (None) or on the block `region`."""
        return self.below(self.delta, region)

    def reach(self, d_star: float) -> float:
        """How far from the sensor an update with first echo d* changes cells: d*."""
        return float(d_star)

    def update(self, sensor_xy: ArrayLike, d_star: float) -> None:
        """Algorithm 1: add the ISM log-odds (eq. 3.8) to the cells within d* of the sensor."""
        p, d_star = _checked_echo(sensor_xy, d_star)
        rows, cols, dx, dy = self.spec.window(p, d_star)
        if rows.start == rows.stop or cols.start == cols.stop:
            return
        u = dx * dx + dy * dy                       # then, in place: (d* − d)/step + 1
        np.sqrt(u, out=u)
        np.subtract(d_star, u, out=u)
        u /= self._step
        u += 1.0
        idx = np.clip(u, 0.0, len(self._lut) - 1, out=u).astype(np.intp)
        self._add(rows, cols, self._lut[idx])
