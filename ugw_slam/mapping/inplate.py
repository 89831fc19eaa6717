"""In-plate points grid of chapter 4 (paper section III.B): eq. 4.6 and its inverse models.

Each cell holds Ô(x) = P(x is outside the plate | x_1:t, z_1:t): 0 in-plate, 0.5 unknown,
1 outside; cells below 0.3 are labelled in-plate. `InPlateGrid` is a binary Bayes filter in
clamped log-odds (eq. 4.6) fed by two inverse models per measurement (sensor p, first echo
d*, previous edge estimate M̂_{t−1}), written out in its docstring because the thesis only
names them:

    disk:  P(O = 1 | d) = 0.5 − (0.5 − β)·Φ((d* − 2σ − d)/σ),   d = |x − p|
    DOA:   P(O = 1 | s) = 0.5 + 0.5·w·Φ((s − σ)/σ),   s = (x − p)·n_k − d*,   w = 2γ − 1

with k the side of M̂_{t−1} nearest to p. Why these models: docs/decisions.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

from ugw_slam.core.errors import GeometryError
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.occupancy import LogOddsGrid, _checked_echo, logit

FloatArray = NDArray[np.float64]


class InPlateGrid(LogOddsGrid):
    """Chapter 4 in-plate points grid (values 0 in-plate / 0.5 unknown / 1 outside).

    Disk model (imperfect first echo). With probability 1 − ε the detector returns the
    distance D to the nearest edge up to a Gaussian error, d* ~ N(D, σ²); otherwise it
    returns something unrelated that carries no information. The disk of radius D around p
    lies on a convex plate, so a cell at distance d from p is in-plate with probability
    Φ((d* − d)/σ), and outside that disk the echo says nothing (0.5). With the one-sided
    97.7 % quantile, a disk of radius d* − 2σ:

        P(O = 1 | d) = ε·0.5 + (1 − ε)·[Φ·0 + (1 − Φ)·0.5] = 0.5 − (0.5 − β)·Φ((d* − 2σ − d)/σ),

    β = ε/2 being the value deep inside the disk (the β of Table 3.1, ε = 2β). It is within
    0.007 of 0.5 for d ≥ d*; cells beyond d* + 6σ are not updated, as in the chapter 3 model
    beyond d*.

    DOA model (direction of arrival from the estimated edges). The first echo comes from the
    nearest edge, so it is attributed to the side k of M̂_{t−1} with the smallest distance
    r_k − p·n_k (and to any other side within 2σ of it, e.g. at a corner): the edge lies on
    the line x·n_k = p·n_k + d*, and every point beyond it is outside a convex plate. With
    s = (x − p)·n_k − d* the signed distance beyond that line and w the probability that
    both the echo and the attributed direction are right, a cell is beyond the edge with
    probability Φ(s/σ); with the line pushed out by σ (84 % one-sided quantile):

        P(O = 1 | s) = w·[Φ·1 + (1 − Φ)·0.5] + (1 − w)·0.5 = 0.5 + 0.5·w·Φ((s − σ)/σ),

    w = 2γ − 1 with γ = P(O = 1) far beyond the line (`mapping.doa_outside`), applied to the
    cells within d* + `mapping.doa_reach` of the sensor.

    Gate: once an estimate exists, the disk model votes only for cells inside M̂_{t−1} (up to
    `mapping.inplate_gate_margin`).
    """

    def __init__(self, spec: GridSpec, *, beta: float, sigma: float, clamp: float,
                 threshold: float, doa_outside: float, doa_reach: float,
                 gate_margin: float = 0.0) -> None:
        super().__init__(spec, clamp)
        if not (0.0 <= beta < 0.5 and sigma > 0 and 0.0 < threshold < 1.0
                and 0.5 <= doa_outside < 1.0 and doa_reach >= 0 and gate_margin >= 0):
            raise GeometryError(
                f"in-plate grid: need 0 ≤ β < 0.5, σ > 0, 0 < threshold < 1, "
                f"0.5 ≤ doa_outside < 1, doa_reach ≥ 0, gate_margin ≥ 0; got β={beta}, "
                f"σ={sigma}, threshold={threshold}, doa_outside={doa_outside}, "
                f"doa_reach={doa_reach}, gate_margin={gate_margin}")
        self.beta, self.sigma, self.threshold = float(beta), float(sigma), float(threshold)
        self.doa_outside, self.doa_reach = float(doa_outside), float(doa_reach)
        self.gate_margin = float(gate_margin)
        self._half = 6.0 * sigma  # tables span ±6σ around the echo circle / edge line
        self._step = sigma / 64.0
        v = np.arange(-self._half, self._half + self._step / 2, self._step)
        disk = 0.5 - (0.5 - beta) * ndtr(v / sigma - 2.0)
        self._disk = logit(np.clip(disk, 1e-9, 0.5)).astype(np.float32)
        self._disk[0] = 0.0
        w = 2.0 * doa_outside - 1.0
        self._doa = logit(0.5 + 0.5 * w * ndtr(v / sigma - 1.0)).astype(np.float32)
        self._doa[0] = 0.0

    @property
    def in_plate(self) -> NDArray[np.bool_]:
        """In-plate cells: value below the ch. 4 threshold (0.3)."""
        return self.in_plate_in(None)

    def in_plate_in(self, region: tuple[slice, slice] | None) -> NDArray[np.bool_]:
        """`in_plate` on the whole grid (None) or on the block `region`."""
        return self.below(self.threshold, region)

    def _lookup(self, table: NDArray[np.float32], x: FloatArray) -> NDArray[np.float32]:
        idx = np.clip((x + self._half) / self._step, 0.0, len(table) - 1)
        return table[idx.astype(np.intp)]

    def reach(self, d_star: float) -> float:
        """How far from the sensor an update with first echo d* changes cells: the disk
        model's d* + 6σ, or the DOA model's d* + doa_reach."""
        return float(d_star) + max(self._half, self.doa_reach)

    def update(self, sensor_xy: ArrayLike, d_star: float,
               edges: tuple[FloatArray, FloatArray] | None = None) -> None:
        """Add the disk model and, given the previous edge estimate (r (4,), θ (4,)), the DOA
        model to the log-odds (eq. 4.6); each over its own bounding box."""
        p, d_star = _checked_echo(sensor_xy, d_star)
        rows, cols, dx, dy = self.spec.window(p, d_star + self._half)
        dist = n = None
        if edges is not None:
            r, theta = (np.asarray(a, dtype=float) for a in edges)
            n = np.stack([np.cos(theta), np.sin(theta)], axis=1)
            dist = r - n @ p
        if rows.start < rows.stop and cols.start < cols.stop:
            delta = self._lookup(self._disk, d_star - np.sqrt(dx * dx + dy * dy))
            if dist is not None:  # gate: disk ∩ M̂ (only sides that can cut the disk)
                for k in np.flatnonzero(dist - self.gate_margin < d_star + self._half):
                    inside = dist[k] + self.gate_margin - (dx * n[k, 0] + dy * n[k, 1])
                    delta = np.where(inside >= 0.0, delta, 0.0)
            self._add(rows, cols, delta)
        if dist is None or self.doa_reach <= 0.0:
            return
        rows, cols, dx, dy = self.spec.window(p, d_star + self.doa_reach)
        if rows.start == rows.stop or cols.start == cols.stop:
            return
        footprint = dx * dx + dy * dy <= (d_star + self.doa_reach) ** 2
        for k in np.flatnonzero(dist <= dist.min() + 2.0 * self.sigma):
            s = dx * n[k, 0] + dy * n[k, 1] - d_star
            self._add(rows, cols, np.where(footprint, self._lookup(self._doa, s), 0.0))
