"""The union of the expected measurement disks along straight paths (the indicator of the
path gain A, explorer.planning.pathgain).

Path k (s_k → g_k, length L_k) is sampled at q_m = s_k + min(mΔ_k, L_k) u_k, and cell c is
covered when some sample's disk holds it, (c_x − q_x)² + (c_y − q_y)² ≤ r_m², with
r_m = max(D_M̂(q_m) − ε, 0). Two exact ways to evaluate that test, the cheaper one taken:

- by cells (`_swept_by_cells`): each disk against the cells between its x ends (cells
  sorted by x), the disks of one sample number in x-sorted groups; the cost follows the
  cells each disk's x range holds;
- by runs (`_swept_by_runs`), for cells on a lattice (the block centres of `gain_cells`):
  on each lattice row a disk holds one run of columns (the test is monotone in |c_x − q_x|),
  found from the chord's ends and then checked with the test itself; a path's runs are OR-ed
  as bit masks. The cost follows the disks and the lattice rows, not the cells a disk holds,
  so it wins when the disks are large against the cells.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: margin [m] of the selection of cells by a disk's x ends; far above rounding, far below a cell
EDGE = 1e-9
#: disks × lattice rows handled at once by `_swept_by_runs`
CHUNK = 1 << 16
#: disks per group in `_swept_by_cells`
GROUP = 256
#: cost of one disk on one lattice row (`_swept_by_runs`) in disk-cell tests (`_swept_by_cells`)
RUN_COST = 2
#: [m] a chord end this far from every column decides the run's end without the test
SURE = 1e-5
#: words of n low bits set, n = 0 … 64
_ONES = np.array([(1 << n) - 1 for n in range(65)], dtype=np.uint64)


def _samples(starts: FloatArray, ends: FloatArray, plate: Plate, step: float,
             shrink: float, first_sample: bool, max_length: FloatArray | None,
             max_samples: int | None) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Every gain sample of every path: path index k, sample number m, centre q (D, 2) and
    radius r (D,), in path order, then sample order (`swept_cells` for the rule)."""
    a, b = starts, ends
    full = np.hypot(*(b - a).T)
    length = full if max_length is None else np.minimum(full, np.maximum(max_length, 0.0))
    steps = np.full(len(a), float(step))
    if max_samples is not None:
        steps = np.maximum(steps, length / max(int(max_samples), 1))
    n = max(int(np.ceil((length / steps).max())), 1)
    safe_len = np.where(full > 0, full, 1.0)
    ms = np.arange(0 if first_sample else 1, n + 1)
    # a path whose end was sampled already would OR the same disk again
    active = (ms[None, :] - 1) * steps[:, None] < length[:, None]
    if first_sample:
        active[:, 0] = True
    k, mi = np.nonzero(active)
    t = np.minimum(ms[mi] * steps[k], length[k]) / safe_len[k]
    q = a[k] + t[:, None] * (b - a)[k]
    return k, ms[mi], q, np.maximum(_edge_distance(plate, q) - shrink, 0.0)


def _edge_distance(plate: Plate, q: FloatArray) -> FloatArray:
    """`plate.signed_distance(q)`: the least r_k − (x cos θ_k + y sin θ_k) over the edges,
    the same numbers taken edge by edge."""
    r, theta = plate.lines
    c, s = np.cos(theta), np.sin(theta)
    out = np.full(len(q), np.inf)
    for e in range(len(r)):
        np.minimum(out, r[e] - (q[:, 0] * c[e] + q[:, 1] * s[e]), out=out)
    return out


def _swept_by_cells(cells: FloatArray, k: IntArray, m: IntArray, q: FloatArray,
                    r: FloatArray, out: BoolArray) -> None:
    """OR the disks (path k, sample m, centre q, radius r) into `out` (K, C): per sample
    number, the disks in groups of GROUP by x, each group against the cells between its
    disks' x ends (a path has one disk per sample number, so a group's rows are distinct)."""
    order = np.argsort(cells[:, 0], kind="stable")
    xs, ys = cells[order, 0], cells[order, 1]
    covered = out[:, order]
    by = np.lexsort((q[:, 0], m))                        # sample number, then x
    ks, ms, qx, qy, rs = k[by], m[by], q[by, 0], q[by, 1], r[by]
    lo = np.searchsorted(xs, qx - rs - EDGE, side="left")
    hi = np.searchsorted(xs, qx + rs + EDGE, side="right")
    new_m = np.r_[True, ms[1:] != ms[:-1]]
    index = np.arange(len(ms))
    since = index - np.maximum.accumulate(np.where(new_m, index, 0))
    starts = np.flatnonzero(new_m | (since % GROUP == 0))
    ends = np.r_[starts[1:], len(ms)]
    c0s, c1s = np.minimum.reduceat(lo, starts), np.maximum.reduceat(hi, starts)
    rr = rs * rs
    for a, b, c0, c1 in zip(starts.tolist(), ends.tolist(), c0s.tolist(), c1s.tolist(),
                            strict=True):
        if c1 <= c0:
            continue
        d2 = (xs[c0:c1] - qx[a:b, None]) ** 2 + (ys[c0:c1] - qy[a:b, None]) ** 2   # (G, C')
        covered[ks[a:b], c0:c1] |= d2 <= rr[a:b, None]
    out[:, order] = covered


def _lattice(values: FloatArray) -> tuple[FloatArray, IntArray] | None:
    """The sorted distinct `values` on an evenly spaced line: the line's points (the values
    themselves where they lie, spacing × index elsewhere) and each value's index on it;
    None when they are not evenly spaced (within 1e-6 of a spacing)."""
    u, inverse = np.unique(values, return_inverse=True)
    if len(u) == 1:
        return u, inverse.ravel()
    h = float(np.diff(u).min())
    at = (u - u[0]) / h
    idx = np.rint(at).astype(np.intp)
    if h <= 0.0 or np.abs(at - idx).max() > 1e-6 or idx[-1] > 4 * len(u) + 64:
        return None
    line = u[0] + h * np.arange(idx[-1] + 1)
    line[idx] = u
    return line, idx[inverse.ravel()]


def _runs(ux: FloatArray, uy: FloatArray, q: FloatArray, r: FloatArray
          ) -> tuple[IntArray, IntArray]:
    """(D, Y) first and end column [j0, j1) of the run of lattice columns ux (evenly spaced)
    that each disk covers on each row uy, by the covering test itself (j0 = j1: none).

    A run's ends come from its chord [q_x − w, q_x + w], w² = r² − (y − q_y)². A column
    SURE m or more from both chord ends is decided: inside, (x − q_x)² ≤ (w − m)² ≤ w² − m²,
    outside, (x − q_x)² ≥ (w + m)² ≥ w² + m², and m² is far above the rounding of the test.
    The few chords with an end nearer a column are settled with the test (`_settle`)."""
    nx, ny = len(ux), len(uy)
    qx, rr = q[:, 0:1], (r * r)[:, None]
    dy2 = uy[None, :] - q[:, 1:2]
    np.multiply(dy2, dy2, out=dy2)                                        # (D, Y)
    w = rr - dy2
    ok = w >= 0.0                        # else dy² > r²: no column passes the test
    h = (ux[-1] - ux[0]) / (nx - 1) if nx > 1 else 1.0     # the spacing (any, for one)
    off = float(np.abs(ux - (ux[0] + h * np.arange(nx))).max())   # columns off the line
    margin = (SURE + off) / h + 1e-9                        # in columns
    np.maximum(w, 0.0, out=w)
    np.sqrt(w, out=w)
    w /= h
    at = (qx - ux[0]) / h
    ends = []
    for t in (at - w, at + w):          # each end within half a column of the lattice
        np.clip(t, -0.5, nx - 0.5, out=t)
        whole = np.floor(t)
        t -= whole                      # its place between two columns
        t -= 0.5
        np.abs(t, out=t)
        ends.append(((whole + 1.0).astype(np.intp), t <= 0.5 - margin))
    (j0, sure0), (j1, sure1) = ends     # j0: first column ≥ the left end; j1: first > right
    j1 = np.where(ok, np.maximum(j1, j0), j0)
    _settle(ux, h, ny, q, r, dy2, j0, j1, np.flatnonzero(ok & ~(sure0 & sure1)))
    return j0, j1


def _settle(ux: FloatArray, h: float, ny: int, q: FloatArray, r: FloatArray,
            dy2: FloatArray, j0: IntArray, j1: IntArray, sel: IntArray) -> None:
    """Put right, with the covering test, the runs [j0, j1) (D, Y) of the flat entries `sel`
    whose ends the chord may have put a column off: each end moves until the test passes
    just inside it and fails just outside it (the test is monotone on either side of q_x);
    a run found empty whose column nearest to q_x passes lay beyond the chord and is grown
    from there."""
    if sel.size == 0:
        return
    nx = len(ux)
    uxp = np.append(ux, np.inf)         # columns −1 (index −1 wraps) and nx fail the test
    f0, f1, fb, qx, rr = j0.ravel(), j1.ravel(), dy2.ravel(), q[:, 0], r * r

    def hit(j: IntArray, at: IntArray) -> BoolArray:
        disk = at // ny
        return (uxp[j] - qx[disk]) ** 2 + fb[at] <= rr[disk]

    def move(at: IntArray, end: IntArray, step: int, grow: bool) -> None:
        """Step `end` of the runs `at` by `step` while the column it reaches passes (grow)
        or while the column it leaves fails (shrink)."""
        while at.size:
            end[at] += step
            if grow:
                at = at[hit(end[at] - 1 if step < 0 else end[at], at)]
            else:
                at = at[f0[at] < f1[at]]
                at = at[~hit(f0[at] if step > 0 else f1[at] - 1, at)]

    out0 = hit(f0[sel] - 1, sel)
    move(sel[out0], f0, -1, True)
    rest = sel[~out0]
    rest = rest[f0[rest] < f1[rest]]
    move(rest[~hit(f0[rest], rest)], f0, 1, False)
    out1 = hit(f1[sel], sel)
    move(sel[out1], f1, 1, True)
    rest = sel[~out1]
    rest = rest[f1[rest] > f0[rest]]
    move(rest[~hit(f1[rest] - 1, rest)], f1, -1, False)
    empty = sel[f0[sel] == f1[sel]]
    near = np.clip(np.rint((qx[empty // ny] - ux[0]) / h).astype(np.intp), 0, nx - 1)
    for jc in (np.maximum(near - 1, 0), near, np.minimum(near + 1, nx - 1)):
        found = empty[hit(jc, empty) & (f0[empty] == f1[empty])]
        if found.size:
            f0[found] = f1[found] = jc[np.searchsorted(empty, found)]
            f1[found] += 1
            move(found, f0, -1, True)
            move(found, f1, 1, True)


def _swept_by_runs(k: IntArray, q: FloatArray, r: FloatArray, out: BoolArray,
                   ux: FloatArray, uy: FloatArray, col: IntArray, row: IntArray) -> None:
    """OR the disks (path k, centre q, radius r) into `out` (K, C), cell c at column col[c]
    and row row[c] of the lattice ux × uy: each disk's runs as bit masks over the columns,
    OR-ed per path and row, then read at the cells."""
    words = -(-len(ux) // 64)
    union = np.zeros((len(out), len(uy), words), dtype=np.uint64)
    chunk = max(CHUNK // len(uy), 1)
    for s in range(0, len(k), chunk):
        kc = k[s:s + chunk]
        j0, j1 = _runs(ux, uy, q[s:s + chunk], r[s:s + chunk])
        first = np.flatnonzero(np.r_[True, kc[1:] != kc[:-1]])     # k is sorted
        for w in range(words):
            lo, hi = (j0, j1) if words == 1 else (np.clip(j0 - 64 * w, 0, 64),
                                                  np.clip(j1 - 64 * w, 0, 64))
            bits = _ONES[hi] & ~_ONES[lo]                                 # (D', Y)
            union[kc[first], :, w] |= np.bitwise_or.reduceat(bits, first, axis=0)
    flags = np.unpackbits(union.astype("<u8").view(np.uint8), axis=2, bitorder="little")
    out |= flags[:, row, col].view(bool)


def swept_cells(cells: FloatArray, starts: FloatArray, ends: FloatArray, plate: Plate,
                step: float, shrink: float, covered: BoolArray | None = None,
                first_sample: bool = False, max_length: FloatArray | None = None,
                max_samples: int | None = None) -> BoolArray:
    """Union of the expected measurement disks along straight paths (the indicator in A).

    For each path k (starts[k] → ends[k]) and sample q_m every `step` (the end included,
    the start only with `first_sample`), the disk of radius max(D_M̂(q_m) − shrink, 0) is
    OR-ed into row k of the (K, C) mask `covered` (zeros when None) and returned. With
    `max_length` (K,), path k ends after that length (the travel budget); with
    `max_samples`, a path longer than that many steps is sampled at length/max_samples.
    Both evaluations (module docstring) give the same mask; the cheaper is taken.
    """
    a, b = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 2:
        raise GeometryError(f"paths: starts {a.shape} and ends {b.shape} must both be (K, 2)")
    if not (np.isfinite(step) and step > 0):
        raise GeometryError(f"step: must be positive, got {step!r}")
    out = (np.zeros((len(a), len(cells)), dtype=bool) if covered is None
           else covered.copy())
    if len(a) == 0 or len(cells) == 0:
        return out
    cells = np.asarray(cells, dtype=float)
    k, m, q, r = _samples(a, b, plate, step, shrink, first_sample, max_length, max_samples)
    if len(k) == 0:
        return out
    lx, ly = _lattice(cells[:, 0]), _lattice(cells[:, 1])
    xs = np.sort(cells[:, 0])
    tests = (np.searchsorted(xs, q[:, 0] + r, side="right")
             - np.searchsorted(xs, q[:, 0] - r, side="left")).sum()
    if lx is not None and ly is not None and RUN_COST * len(k) * len(ly[0]) < tests:
        _swept_by_runs(k, q, r, out, lx[0], ly[0], lx[1], ly[1])
    else:
        _swept_by_cells(cells, k, m, q, r, out)
    return out
