"""The clearance bound: what the first echoes alone prove about the distance to the edges.

`ClearanceGrid` keeps the convex hull of the echo disks (a lower bound of the edge distance,
used by the explorer's safe motion) and the 1-Lipschitz bounds of the nearest mapped echoes,
which gate too-long first echoes (`offer`); `gate_echoes` replays that gate over a
recorded run, so offline processing drops the same echoes as the exploration loop did.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the newest disks a later echo may still retract: 5 measurements, 10 cm of travel at the
#: default Δ (see docs/decisions.md)
PROBATION = 5
#: the echo gate asks the NEIGHBOURS mapped echoes nearest to the sensor (`upper_bound`,
#: `lower_bound`): a new echo above the upper bound of any of them is dropped (never folded
#: into K, not even clipped to that bound); one below the lower bound that QUORUM of them agree
#: on is disputed as too short: it enters K (its disk is small, the safe side), the maps do not
#: get it and it does not vote (see docs/decisions.md)
NEIGHBOURS = 6
QUORUM = 2
#: mapped echoes that, as a minority of the neighbours asked (fewer than half, and at least
#: QUORUM of the others let the echo pass), drop MINORITY_VETOES new echoes in a row lose their
#: votes: they are the too-short ones (see docs/decisions.md)
MINORITY_VETOES = 3


class Verdict(NamedTuple):
    """What the echo gate made of one first echo (`ClearanceGrid.offer`)."""

    mapped: float | None     # the echo the maps get: None when dropped or disputed
    dropped: bool            # too long for one of the nearest mapped echoes
    retracted: int           # probation disks it showed too long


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
    e(x) ≤ d*_k + |x − s_k| for each k; a new echo above the least of these bounds over the
    NEIGHBOURS mapped echoes nearest to it is clipped to it before it enters K (the lower
    statement is the safe one); the gate (`offer`) asks the same echoes.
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
        # echo disks (s_k, d*_k clipped, d*_k as heard, 1 if it votes else 0, caller's tag,
        # serial number) in a buffer that doubles when full; the first `_n` rows are in use.
        # The mapped ones vote in the gate (a retracted disk is gone, so its echo no longer
        # votes; a veto by a minority, see MINORITY_VETOES, takes the vote and leaves the disk)
        self._disks = np.empty((64, 7))
        self._serial = 0
        #: the tags (`update`) of every disk retracted so far, in order
        self.retracted_tags: list[int] = []
        #: the tags of the mapped echoes whose vote a veto by a minority took (`unvote`), in order
        self.unvoted_tags: list[int] = []
        self._vetoes: dict[float, int] = {}   # serial of a minority vetoer → drops in a row
        # the probation disks a too-short echo showed too long, for the next to confirm
        self._contested: BoolArray | None = None
        self._n = 0

    def _nearest(self, point: ArrayLike) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
        """Rows, d*_k as heard and |x − s_k| of the NEIGHBOURS mapped echoes (voting disks
        in K) nearest to x."""
        p = as_points(point, "point")[0]
        disks = self._disks[:self._n]
        rows = np.flatnonzero(disks[:, 4] == 1.0)
        d = np.hypot(disks[rows, 0] - p[0], disks[rows, 1] - p[1])
        if len(d) > NEIGHBOURS:
            near = np.argpartition(d, NEIGHBOURS - 1)[:NEIGHBOURS]
            rows, d = rows[near], d[near]
        return rows, disks[rows, 3], d

    def upper_bound(self, point: ArrayLike) -> float:
        """The least d*_k + |x − s_k| over the NEIGHBOURS mapped echoes nearest to x; +inf
        without one. Only mapped echoes vote, not the dropped or disputed ones (see
        docs/decisions.md)."""
        _, echo, d = self._nearest(point)
        return float((echo + d).min()) if len(echo) else float("inf")

    def lower_bound(self, point: ArrayLike, quorum: int = 1) -> float:
        """The `quorum`-th largest d*_k − |x − s_k| over the NEIGHBOURS mapped echoes
        nearest to x: the edge distance at x that `quorum` of them agree it is at least;
        −inf with fewer. Only mapped echoes vote: a run of too-long echoes, a farther edge
        heard for a missed nearest one, would otherwise out-vote the true one after it, and
        a single voter, a too-long first echo, all the true ones."""
        _, echo, d = self._nearest(point)
        if len(echo) < quorum:
            return float("-inf")
        return float(-np.partition(-(echo - d), quorum - 1)[quorum - 1])

    def offer(self, sensor_xy: ArrayLike, first_echo: float | None, gate: float,
              tag: int = -1, scale: float = 1.0) -> Verdict:
        """The echo gate, then the update. A first echo more than `gate` above the bound of
        one of the nearest mapped echoes is dropped; one more than `gate` below the lower
        bound QUORUM of them agree on is disputed: folded in (`update` with `short`: it
        only contests the disks it shows too long, and it does not vote), not mapped; any
        other is folded in and mapped (`tag` as in `update`). Mapped echoes that as a minority
        drop MINORITY_VETOES echoes in a row lose their votes (`unvote`). `scale` as in
        `update`."""
        if first_echo is None or not np.isfinite(first_echo) or first_echo <= 0.0:
            return Verdict(first_echo, False, 0)
        rows, echo, d = self._nearest(sensor_xy)
        over = first_echo > echo + d + gate
        if over.any():
            self._note_veto(rows[over], len(rows))
            return Verdict(None, True, 0)
        self._vetoes = {}
        short = first_echo < self.lower_bound(sensor_xy, QUORUM) - gate
        retracted = self.update(sensor_xy, first_echo, short=short, tag=tag, scale=scale)
        return Verdict(None if short else first_echo, False, retracted)

    def _note_veto(self, vetoers: NDArray[np.intp], asked: int) -> None:
        """Count a drop by a minority of the neighbours asked (fewer than half, with at least
        QUORUM others letting the echo pass) for each of them; a vetoer's MINORITY_VETOES-th drop
        in a row takes its vote. A drop by a majority ends every count."""
        v = len(vetoers)
        if 2 * v >= asked or asked - v < QUORUM:
            self._vetoes = {}
            return
        serials = self._disks[vetoers, 6]
        self._vetoes = {float(s): self._vetoes.get(float(s), 0) + 1 for s in serials}
        for row, serial in zip(vetoers, serials, strict=True):
            if self._vetoes[float(serial)] >= MINORITY_VETOES:
                self.unvote(int(self._disks[row, 5]), row=int(row))

    def unvote(self, tag: int, row: int | None = None) -> None:
        """Take the vote of the mapped echo tagged `tag` (or of disk `row`); its disk stays in
        K (a too-short echo's disk is the safe side). Listed in `unvoted_tags`."""
        if row is None:
            hits = np.flatnonzero(self._disks[:self._n, 5] == tag)
            if hits.size == 0:
                return
            row = int(hits[0])
        self._disks[row, 4] = 0.0
        self.unvoted_tags.append(int(self._disks[row, 5]))
        self._vetoes.pop(float(self._disks[row, 6]), None)

    def update(self, sensor_xy: ArrayLike, first_echo: float | None,
               short: bool = False, tag: int = -1, scale: float = 1.0) -> int:
        """Fold in one measurement; a missing echo (None) says nothing and is skipped.

        The newest `probation` disks stay on probation: a new echo that shows the echo of
        one of them too long for a 1-Lipschitz edge distance, d_k > d + |s − s_k| +
        2·tolerance, retracts it (a run of too-long echoes that passed the gate, typically a
        farther edge heard for a missed nearest one while the sensor crosses a mid-line,
        would otherwise widen K beyond the plate for good), and its echo no longer votes in
        the gate. The echo as heard is tested, not the disk clipped from it. A `short` echo
        (one the gate found too short) does not vote, and it only contests the disks it shows
        too long; the next echo found too short as well confirms: the contested disks it
        shows too long are retracted. (Why each rule: see docs/decisions.md.)
        `tag` (the caller's index of the measurement) is listed in `retracted_tags` when the
        disk is retracted. `scale` ≤ 1 shrinks the disk to scale × the echo (the waves may be
        slower than the model), while the gate and the votes keep the echo as heard. Returns
        the number of disks retracted."""
        if first_echo is None or not np.isfinite(first_echo) or first_echo <= 0.0:
            return 0
        s = as_points(sensor_xy, "sensor_xy")[0]
        disks = self._disks[:self._n]
        wrong = np.zeros(self._n, dtype=bool)
        lo = max(self._n - self.probation, 0)
        wrong[lo:] = disks[lo:, 3] > (first_echo + 2.0 * self.tolerance
                                      + np.hypot(disks[lo:, 0] - s[0], disks[lo:, 1] - s[1]))
        contested, self._contested = self._contested, None
        if short:
            drop = wrong & contested if contested is not None else np.zeros_like(wrong)
            self._contested = wrong & ~drop
        else:
            drop = wrong
        retracted = int(np.count_nonzero(drop))
        if retracted:
            self.retracted_tags.extend(int(t) for t in disks[drop, 5])
            self._disks[:self._n - retracted] = disks[~drop]
            self._n -= retracted
            kept = self._disks[:self._n]
            self.support = (kept[:, :2] @ self.normals.T
                            + (kept[:, 2] - self.tolerance)[:, None]).max(axis=0, initial=-np.inf)
            if self._contested is not None:
                self._contested = self._contested[~drop]
        if self._contested is not None:
            self._contested = np.append(self._contested, False)
        # the disk is clipped, its vote is the echo as detected: clipped, it would pass a
        # veto on
        heard = first_echo
        first_echo = scale * min(float(first_echo), self.upper_bound(s))
        if self._n == len(self._disks):
            self._disks = np.concatenate([self._disks, np.empty_like(self._disks)])
        self._disks[self._n] = (s[0], s[1], first_echo, heard, 0.0 if short else 1.0, tag,
                                self._serial)
        self._n += 1
        self._serial += 1
        np.maximum(self.support, self.normals @ s + (first_echo - self.tolerance),
                   out=self.support)
        return retracted

    def echoes(self) -> FloatArray:
        """(T, 3) sensor position and first echo as heard of every mapped echo, in order."""
        disks = self._disks[:self._n]
        return disks[disks[:, 4] == 1.0][:, [0, 1, 3]].copy()

    def clearance(self, points: ArrayLike) -> FloatArray:
        """c(x) at each point (negative outside K, −inf before the first echo)."""
        p = as_points(points, "points")
        return (self.support[None, :] - p @ self.normals.T).min(axis=1)

    def _spans(self, margin: float, rows: NDArray[np.intp]
               ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Per grid row: the x range [x_l, x_r] of the cell centres of `mask(margin)` and
        whether the row holds any, from the half-planes x·n(θ) ≤ h(θ) − margin − cell/√2."""
        spec = self.spec
        b0 = self.support - (margin + spec.cell / np.sqrt(2.0))
        ys = spec.origin[1] + (rows + 0.5) * spec.cell
        c, sn = self.normals[:, 0], self.normals[:, 1]
        b = b0[None, :] - ys[:, None] * sn[None, :]                     # (ny, n_theta)
        right, left, flat = c > 1e-9, c < -1e-9, np.abs(c) <= 1e-9
        xr = (b[:, right] / c[right]).min(axis=1)
        xl = (b[:, left] / c[left]).max(axis=1)
        return xl, xr, (b[:, flat] >= 0.0).all(axis=1) & (xl <= xr)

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
        xl, xr, rows_ok = self._spans(margin, np.arange(r0, r1))
        if not rows_ok.any():
            return out
        xs = spec.origin[0] + (np.arange(c0, c1) + 0.5) * spec.cell
        block = out[r0:r1, c0:c1]
        block[rows_ok] = ((xs[None, :] >= xl[rows_ok, None])
                          & (xs[None, :] <= xr[rows_ok, None]))
        return out

    def mask_at(self, margin: float, rows: NDArray[np.intp], cols: NDArray[np.intp]
                ) -> BoolArray:
        """`mask(margin)` at the cells (rows, cols) of the grid alone (without `within`):
        the same row spans, computed once per distinct row."""
        if not self._n:
            return np.zeros(np.shape(rows), dtype=bool)
        distinct, inverse = np.unique(rows, return_inverse=True)
        xl, xr, rows_ok = self._spans(margin, distinct)
        at = inverse.reshape(np.shape(rows))
        xs = self.spec.origin[0] + (cols + 0.5) * self.spec.cell
        return rows_ok[at] & (xs >= xl[at]) & (xs <= xr[at])


def start_order(echoes: Sequence[float | None]) -> list[int]:
    """The order in which the gate hears the start measurements (taken at one position):
    nearest to their median echo first, missing echoes last, so that the first voter is a
    typical echo rather than an outlier nothing could contradict yet."""
    found = [e for e in echoes if e is not None]
    median = float(np.median(found)) if found else 0.0
    return sorted(range(len(echoes)), key=lambda k: (echoes[k] is None,
                                                     abs((echoes[k] or 0.0) - median)))


def gate_echoes(spec: GridSpec, sensor_xy: ArrayLike, echoes: Sequence[float | None],
                gate: float, tolerance: float, start: int = 1) -> list[float | None]:
    """The first echoes of a run in order, with those the gate drops or disputes set to
    None: the same decisions as the exploration loop's (`ClearanceGrid.offer`, the first
    `start` measurements heard in `start_order`)."""
    xy = as_points(sensor_xy, "sensor_xy")
    if len(xy) != len(echoes):
        raise ValueError(f"gate_echoes: {len(xy)} positions but {len(echoes)} echoes")
    clearance = ClearanceGrid(spec, tolerance=tolerance)
    out: list[float | None] = list(echoes)
    head = min(max(int(start), 1), len(out))
    order = [*start_order(out[:head]), *range(head, len(out))]
    for k in order:
        out[k] = clearance.offer(xy[k], echoes[k], gate).mapped
    return out
