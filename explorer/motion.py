"""Safe motion of the sensor: only through cells currently labelled in-plate.

The labelled region is a union of disks around past sensor positions and is not convex, so a
motion goes straight when every cell along the segment is safe, and otherwise follows the
shortest 8-connected path through safe cells (Dijkstra with scipy.sparse.csgraph on a grid
coarsened by an integer factor), shortened by line-of-sight.

On top of the in-plate label, `ClearanceGrid` keeps a lower bound of the distance to the
true edge that follows from the first echoes alone (the convex hull of the echo disks lies on
the convex plate). Requiring it to be at least a margin along the path keeps the sensor that
far from every edge whenever the echoes are not overestimated, while the radius grid (ρ)
keeps the goals themselves away from the edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ugw_slam.errors import GeometryError
from ugw_slam.geometry import as_points
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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

    def __init__(self, spec: GridSpec, n_theta: int = 360, tolerance: float = 0.0) -> None:
        self.spec = spec
        self.tolerance = float(tolerance)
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

    def update(self, sensor_xy: ArrayLike, first_echo: float | None) -> None:
        """Fold in one measurement; a missing echo (None) says nothing and is skipped."""
        if first_echo is None or not np.isfinite(first_echo) or first_echo <= 0.0:
            return
        s = as_points(sensor_xy, "sensor_xy")[0]
        first_echo = min(float(first_echo), self.upper_bound(s))
        if self._n == len(self._disks):
            self._disks = np.concatenate([self._disks, np.empty_like(self._disks)])
        self._disks[self._n] = (s[0], s[1], first_echo)
        self._n += 1
        np.maximum(self.support, self.normals @ s + (first_echo - self.tolerance),
                   out=self.support)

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


def safe_cells(in_plate: BoolArray, clearance_ok: BoolArray | None = None) -> BoolArray:
    """Cells the sensor may cross: labelled in-plate and (if given) far enough from every
    edge by the echo bound (`ClearanceGrid.mask`)."""
    safe = np.asarray(in_plate, dtype=bool)
    if clearance_ok is not None:
        if clearance_ok.shape != safe.shape:
            raise GeometryError(f"clearance mask: shape {clearance_ok.shape} does not match "
                                f"the grid {safe.shape}")
        safe = safe & clearance_ok
    return safe


def _lookup(safe: BoolArray, spec: GridSpec, pts: FloatArray) -> BoolArray:
    j = np.floor((pts[..., 0] - spec.origin[0]) / spec.cell).astype(np.intp)
    i = np.floor((pts[..., 1] - spec.origin[1]) / spec.cell).astype(np.intp)
    ny, nx = spec.shape
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    return inside & safe[np.clip(i, 0, ny - 1), np.clip(j, 0, nx - 1)]


def _segments_clear(safe: BoolArray, spec: GridSpec, a: FloatArray, b: FloatArray) -> BoolArray:
    """For segments a[k] → b[k] (both (K, 2)): is every sample (spacing ≤ cell/4) safe?"""
    length = np.hypot(*(b - a).T)
    n = int(np.ceil(length.max(initial=0.0) / (0.25 * spec.cell))) + 2
    t = np.linspace(0.0, 1.0, n)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    return _lookup(safe, spec, pts).all(axis=1)


def segment_clear(safe: BoolArray, spec: GridSpec, a: ArrayLike, b: ArrayLike) -> bool:
    """True when the straight sensor path a → b stays in safe cells."""
    pa, pb = as_points(a, "segment start"), as_points(b, "segment end")
    return bool(_segments_clear(safe, spec, pa, pb)[0])


def path_clear(safe: BoolArray, spec: GridSpec, waypoints: ArrayLike) -> bool:
    """True when the whole polyline stays in safe cells."""
    w = as_points(waypoints, "waypoints")
    if len(w) < 2:
        return bool(_lookup(safe, spec, w).all())
    return bool(_segments_clear(safe, spec, w[:-1], w[1:]).all())


@dataclass(frozen=True)
class Path:
    """Waypoints (M, 2) from the sensor; `reaches_goal` is False when the goal itself is not
    safely reachable and the path ends at the reachable safe cell closest to it."""

    waypoints: FloatArray
    reaches_goal: bool

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.waypoints, axis=0).T).sum())


def approachable(safe: BoolArray, spec: GridSpec, start: ArrayLike, points: ArrayLike,
                 min_progress: float | None = None, window: float | None = None) -> BoolArray:
    """For each point: can a safe motion bring the sensor closer to it by `min_progress`
    (default one cell)? Uses the 8-connected safe component of the start and, per point, the
    nearest cell of that component (Euclidean distance transform), all vectorised.
    With `window` [m], only safe cells within that box around the start are considered
    (faster; cells reachable only through paths leaving the box count as unreachable)."""
    s = as_points(start, "start")[0]
    pts = as_points(points, "points")
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    step = spec.cell if min_progress is None else min_progress
    si, sj = spec.index(s)
    pi, pj = spec.index(pts)
    if window is not None:
        half = int(np.ceil(window / spec.cell))
        box = np.zeros_like(safe)
        box[max(si[0] - half, 0):si[0] + half + 1, max(sj[0] - half, 0):sj[0] + half + 1] = True
        safe = safe & box
    rows, cols = np.nonzero(safe)
    r0 = int(min(rows.min(initial=si[0]), si[0], pi.min()))
    r1 = int(max(rows.max(initial=si[0]), si[0], pi.max())) + 1
    c0 = int(min(cols.min(initial=sj[0]), sj[0], pj.min()))
    c1 = int(max(cols.max(initial=sj[0]), sj[0], pj.max())) + 1
    window = safe[r0:r1, c0:c1].copy()
    window[si[0] - r0, sj[0] - c0] = True
    labels, _ = ndimage.label(window, structure=np.ones((3, 3), dtype=bool))
    reach = labels == labels[si[0] - r0, sj[0] - c0]
    _, (ni, nj) = ndimage.distance_transform_edt(~reach, return_indices=True)
    qi, qj = ni[pi - r0, pj - c0] + r0, nj[pi - r0, pj - c0] + c0
    q = np.column_stack([spec.origin[0] + (qj + 0.5) * spec.cell,
                         spec.origin[1] + (qi + 0.5) * spec.cell])
    progress = np.hypot(*(pts - s).T) - np.hypot(*(pts - q).T)
    return progress >= step


_NEIGHBOURS = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0)))


def _coarse_safe(safe: BoolArray, factor: int) -> BoolArray:
    """A coarse cell is safe when every fine cell under it is (conservative)."""
    ny, nx = safe.shape
    cy, cx = -(-ny // factor), -(-nx // factor)
    padded = np.zeros((cy * factor, cx * factor), dtype=bool)
    padded[:ny, :nx] = safe
    return padded.reshape(cy, factor, cx, factor).all(axis=(1, 3))


def plan_path(safe: BoolArray, spec: GridSpec, start: ArrayLike, goal: ArrayLike,
              coarsen: int = 2, tail: float | None = None) -> Path | None:
    """Sensor path start → goal through safe cells (sec. 3.1 safety), or None if stuck.

    Straight when the segment is clear, or up to where it leaves the safe cells for good when
    that happens within `tail` of the goal (default 3 cells; the loop passes its safety
    margin plus 3 cells, since a frontier goal lies about that far outside the safe cells);
    otherwise Dijkstra over the safe cells coarsened by
    `coarsen`, followed by line-of-sight shortening. If the goal is not reachable, the path
    ends at the reachable coarse cell nearest to the goal; None if that is the start itself.
    """
    s = as_points(start, "start")[0]
    g = as_points(goal, "goal")[0]
    if safe.shape != spec.shape:
        raise GeometryError(f"safe: shape {safe.shape} does not match the grid {spec.shape}")
    tail = 3.0 * spec.cell if tail is None else tail
    straight = _straight_prefix(safe, spec, s, g, tail)
    if straight is not None:
        return straight
    if coarsen < 1:
        raise GeometryError(f"coarsen: must be >= 1, got {coarsen}")
    cell = spec.cell * coarsen
    coarse = _coarse_safe(safe, coarsen)
    cy, cx = coarse.shape
    si = min(max(int((s[1] - spec.origin[1]) // cell), 0), cy - 1)
    sj = min(max(int((s[0] - spec.origin[0]) // cell), 0), cx - 1)
    coarse[si, sj] = True  # the sensor's own cell is always a node
    ids = np.full(coarse.shape, -1, dtype=np.intp)
    nodes_i, nodes_j = np.nonzero(coarse)
    ids[nodes_i, nodes_j] = np.arange(nodes_i.size)
    src, dst, wts = [], [], []
    for di, dj, w in _NEIGHBOURS:
        a = ids[0:cy - di, max(-dj, 0):cx - max(dj, 0)]
        b = ids[di:cy, max(dj, 0):cx - max(-dj, 0)]
        ok = (a >= 0) & (b >= 0)
        src.append(a[ok])
        dst.append(b[ok])
        wts.append(np.full(int(ok.sum()), w * cell))
    n = nodes_i.size
    graph = coo_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))),
                       shape=(n, n)).tocsr()
    start_id = int(ids[si, sj])
    dist, pred = dijkstra(graph, directed=False, indices=start_id, return_predecessors=True)
    centres = np.column_stack([spec.origin[0] + (nodes_j + 0.5) * cell,
                               spec.origin[1] + (nodes_i + 0.5) * cell])
    reachable = np.isfinite(dist)
    gap = np.where(reachable, np.hypot(*(centres - g).T), np.inf)
    target = int(np.argmin(gap))
    if target == start_id:
        return None
    chain = [target]
    while chain[-1] != start_id:
        chain.append(int(pred[chain[-1]]))
    pts = np.vstack([s, centres[chain[::-1][1:]]])
    reaches = bool(segment_clear(safe, spec, pts[-1], g))
    if reaches:
        pts = np.vstack([pts, g])
    return Path(_shorten(safe, spec, pts), reaches)


def _straight_prefix(safe: BoolArray, spec: GridSpec, s: FloatArray, g: FloatArray,
                     tail: float) -> Path | None:
    """The straight path when the segment s → g is clear, or, when it leaves the safe cells
    only once and for good within `tail` of g, the clear part of it; else None."""
    length = float(np.hypot(*(g - s)))
    n = int(np.ceil(length / (0.25 * spec.cell))) + 2
    t = np.linspace(0.0, 1.0, n)
    ok = _lookup(safe, spec, s[None, :] + t[:, None] * (g - s)[None, :])
    if ok.all():
        return Path(np.stack([s, g]), True)
    first_bad = int(np.argmin(ok))
    if ok[first_bad:].any() or (1.0 - t[first_bad]) * length > tail:
        return None
    end = s + t[max(first_bad - 1, 0)] * (g - s)
    if np.hypot(*(end - s)) <= 1e-3:
        return None
    return Path(np.stack([s, end]), False)


def _shorten(safe: BoolArray, spec: GridSpec, pts: FloatArray) -> FloatArray:
    """Line-of-sight shortening: from each kept vertex jump to the farthest visible one."""
    keep = [0]
    while keep[-1] < len(pts) - 1:
        i = keep[-1]
        later = pts[i + 1:]
        visible = _segments_clear(safe, spec, np.repeat(pts[i:i + 1], len(later), 0), later)
        visible[0] = True  # consecutive path vertices are connected by construction
        keep.append(i + 1 + int(np.flatnonzero(visible).max()))
    return pts[keep]
