"""Safe motion of the sensor: only through cells currently labelled in-plate.

The labelled region is a union of disks around past sensor positions and is not convex, so a
motion goes straight when every cell along the segment is safe, and otherwise follows the
shortest 8-connected path through safe cells (Dijkstra with scipy.sparse.csgraph on a grid
coarsened by an integer factor), shortened by line-of-sight. When that shortening can only
end in one straight move to the reachable cell nearest the goal, the move is given without
the search (`_straight_to_nearest`, the same path).

On top of the in-plate label, `ClearanceGrid` (ugw_slam.mapping.clearance) keeps a lower
bound of the distance to the true edge that follows from the first echoes alone (the convex
hull of the echo disks lies on the convex plate). Requiring it to be at least a margin along
the path keeps the sensor that far from every edge whenever the echoes are not
overestimated, while the radius grid (ρ) keeps the goals themselves away from the edges.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: the safe cells as a grid, or as a test of cells (rows, cols) inside the grid
SafeCells = BoolArray | Callable[[NDArray[np.intp], NDArray[np.intp]], BoolArray]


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


def _lookup(safe: SafeCells, spec: GridSpec, pts: FloatArray) -> BoolArray:
    """Is the cell holding each point safe (False off the grid)?"""
    j = np.floor((pts[..., 0] - spec.origin[0]) / spec.cell).astype(np.intp)
    i = np.floor((pts[..., 1] - spec.origin[1]) / spec.cell).astype(np.intp)
    ny, nx = spec.shape
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    if not isinstance(safe, np.ndarray):
        out = np.zeros(inside.shape, dtype=bool)
        out[inside] = safe(i[inside], j[inside])
        return out
    return inside & safe[np.clip(i, 0, ny - 1), np.clip(j, 0, nx - 1)]


def _segments_clear(safe: SafeCells, spec: GridSpec, a: FloatArray, b: FloatArray,
                    samples: int | None = None) -> BoolArray:
    """For segments a[k] → b[k] (both (K, 2)): is every sample (spacing ≤ cell/4 on the
    longest, or `samples` per segment) safe?"""
    length = np.hypot(*(b - a).T)
    n = (int(np.ceil(length.max(initial=0.0) / (0.25 * spec.cell))) + 2 if samples is None
         else samples)
    t = np.linspace(0.0, 1.0, n)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    return _lookup(safe, spec, pts).all(axis=1)


def segment_clear(safe: BoolArray, spec: GridSpec, a: ArrayLike, b: ArrayLike) -> bool:
    """True when the straight sensor path a → b stays in safe cells."""
    pa, pb = as_points(a, "segment start"), as_points(b, "segment end")
    return bool(_segments_clear(safe, spec, pa, pb)[0])


def path_clear(safe: SafeCells, spec: GridSpec, waypoints: ArrayLike) -> bool:
    """True when the whole polyline stays in safe cells (a grid, or a test of cells)."""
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


class ReachMap:
    """The start's 8-connected safe component and, for every cell of a box, its nearest cell
    of that component (one Euclidean distance transform with indices); the box is the
    bounding box of the safe cells, the start and `cover` (e.g. the in-plate cells, which
    hold every frontier point), so one map answers `gap` for many point sets."""

    def __init__(self, safe: BoolArray, spec: GridSpec, start: ArrayLike,
                 cover: BoolArray | None = None) -> None:
        s = as_points(start, "start")[0]
        si, sj = spec.index(s)
        self.spec, self.start = spec, (int(si[0]), int(sj[0]))
        both = safe if cover is None else (safe | cover)
        rows, cols = np.flatnonzero(both.any(axis=1)), np.flatnonzero(both.any(axis=0))
        self.box = (int(min(rows.min(initial=si[0]), si[0])),
                    int(max(rows.max(initial=si[0]), si[0])) + 1,
                    int(min(cols.min(initial=sj[0]), sj[0])),
                    int(max(cols.max(initial=sj[0]), sj[0])) + 1)
        r0, r1, c0, c1 = self.box
        block = safe[r0:r1, c0:c1].copy()
        block[si[0] - r0, sj[0] - c0] = True
        labels, _ = ndimage.label(block, structure=np.ones((3, 3), dtype=bool))
        reach = labels == labels[si[0] - r0, sj[0] - c0]
        self._ni, self._nj = ndimage.distance_transform_edt(~reach, return_distances=False,
                                                            return_indices=True)

    def covers(self, points: FloatArray) -> bool:
        pi, pj = self.spec.index(points)
        r0, r1, c0, c1 = self.box
        return bool(np.all((pi >= r0) & (pi < r1) & (pj >= c0) & (pj < c1)))

    def gap(self, points: ArrayLike) -> FloatArray:
        """Distance from each point to its nearest cell of the component (points inside
        the box; GeometryError otherwise)."""
        pts = as_points(points, "points")
        if not self.covers(pts):
            raise GeometryError("ReachMap.gap: a point lies outside the map's box")
        pi, pj = self.spec.index(pts)
        r0, _, c0, _ = self.box
        qi, qj = self._ni[pi - r0, pj - c0] + r0, self._nj[pi - r0, pj - c0] + c0
        spec = self.spec
        q = np.column_stack([spec.origin[0] + (qj + 0.5) * spec.cell,
                             spec.origin[1] + (qi + 0.5) * spec.cell])
        return np.hypot(*(pts - q).T)


def reach_gap(safe: BoolArray, spec: GridSpec, start: ArrayLike, points: ArrayLike,
              window: float | None = None) -> FloatArray:
    """For each point, its distance to the nearest cell of the start's 8-connected safe
    component (the closest a safe motion can bring the sensor to it), via one `ReachMap`.
    With `window` [m], only safe cells within that box around the start count (faster;
    cells reachable only through paths leaving the box count as unreachable)."""
    s = as_points(start, "start")[0]
    pts = as_points(points, "points")
    if len(pts) == 0:
        return np.zeros(0)
    if window is not None:
        si, sj = spec.index(s)
        half = int(np.ceil(window / spec.cell))
        box = np.zeros_like(safe)
        box[max(si[0] - half, 0):si[0] + half + 1, max(sj[0] - half, 0):sj[0] + half + 1] = True
        safe = safe & box
    cover = np.zeros_like(safe)
    pi, pj = spec.index(pts)
    cover[pi, pj] = True
    return ReachMap(safe, spec, s, cover).gap(pts)


def approachable(safe: BoolArray, spec: GridSpec, start: ArrayLike, points: ArrayLike,
                 min_progress: float | None = None, window: float | None = None) -> BoolArray:
    """For each point: can a safe motion bring the sensor closer to it by `min_progress`
    (default one cell)? The progress is |p − s| − `reach_gap` (same `window`)."""
    s = as_points(start, "start")[0]
    pts = as_points(points, "points")
    step = spec.cell if min_progress is None else min_progress
    gap = reach_gap(safe, spec, s, pts, window)
    return np.hypot(*(pts - s).T) - gap >= step


#: the neighbours (Δrow, Δcol, length in cells) a node links to, in increasing node order
_NEIGHBOURS = ((0, 1, 1.0), (1, -1, np.sqrt(2.0)), (1, 0, 1.0), (1, 1, np.sqrt(2.0)))


def _grid_graph(coarse: BoolArray, cell: float
                ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], csr_matrix]:
    """The 8-connected graph of the True cells of `coarse`: node ids (−1 elsewhere), the
    nodes' rows and columns, and the links from each node to its later neighbours (length
    in metres) as a CSR matrix with sorted columns, row by row (no COO sort needed)."""
    cy, cx = coarse.shape
    ids = np.full(coarse.shape, -1, dtype=np.intp)
    nodes_i, nodes_j = np.nonzero(coarse)
    n = nodes_i.size
    ids[nodes_i, nodes_j] = np.arange(n)
    padded = np.full((cy + 1, cx + 2), -1, dtype=np.intp)
    padded[:cy, 1:cx + 1] = ids
    later = np.stack([padded[nodes_i + di, nodes_j + 1 + dj] for di, dj, _ in _NEIGHBOURS],
                     axis=1)                                              # (n, 4)
    linked = later >= 0
    lengths = np.array([w * cell for _, _, w in _NEIGHBOURS])
    indptr = np.concatenate([[0], np.cumsum(np.count_nonzero(linked, axis=1))])
    graph = csr_matrix((np.broadcast_to(lengths, later.shape)[linked], later[linked], indptr),
                       shape=(n, n))
    return ids, nodes_i, nodes_j, graph


def _coarse_safe(safe: BoolArray, factor: int) -> BoolArray:
    """A coarse cell is safe when every fine cell under it is (conservative)."""
    ny, nx = safe.shape
    cy, cx = -(-ny // factor), -(-nx // factor)
    padded = np.zeros((cy * factor, cx * factor), dtype=bool)
    padded[:ny, :nx] = safe
    coarse = padded[::factor, ::factor].copy()
    for a in range(factor):                # the AND of the factor² offsets, one at a time
        for b in range(factor):
            coarse &= padded[a::factor, b::factor]
    return coarse


def plan_path(safe: BoolArray, spec: GridSpec, start: ArrayLike, goal: ArrayLike,
              coarsen: int = 2, tail: float | None = None) -> Path | None:
    """Sensor path start → goal through safe cells (sec. 3.1 safety), or None if stuck.

    Straight when the segment is clear, or up to where it leaves the safe cells for good when
    that happens within `tail` of the goal (default 3 cells; the loop passes its safety
    margin plus 3 cells, since a frontier goal lies about that far outside the safe cells);
    otherwise Dijkstra over the safe cells coarsened by
    `coarsen`, followed by line-of-sight shortening. If the goal is not reachable, the path
    ends at the reachable coarse cell nearest to the goal; if that is the start itself, the
    search is repeated on the fine cells, and None if it is the start there too.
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
    direct = _straight_to_nearest(safe, spec, coarse, (si, sj), cell, s, g)
    if direct is not None:
        return direct
    ids, nodes_i, nodes_j, graph = _grid_graph(coarse, cell)
    start_id = int(ids[si, sj])
    dist, pred = dijkstra(graph, directed=False, indices=start_id, return_predecessors=True)
    centres = np.column_stack([spec.origin[0] + (nodes_j + 0.5) * cell,
                               spec.origin[1] + (nodes_i + 0.5) * cell])
    reachable = np.isfinite(dist)
    # rounded, so that a tie goes to the first node (row-major) wherever the grid's origin
    # lies: a grown grid gives the same path
    gap = np.where(reachable, np.round(np.hypot(*(centres - g).T), 9), np.inf)
    target = int(np.argmin(gap))
    if target == start_id:
        # a thin safe strip (a sensor held near an edge) has no coarse cell; the fine grid
        # may still connect it (see docs/decisions.md)
        return None if coarsen == 1 else plan_path(safe, spec, s, g, 1, tail)
    chain = [target]
    while chain[-1] != start_id:
        chain.append(int(pred[chain[-1]]))
    pts = np.vstack([s, centres[chain[::-1][1:]]])
    reaches = bool(segment_clear(safe, spec, pts[-1], g))
    if reaches:
        pts = np.vstack([pts, g])
    return Path(_shorten(safe, spec, pts), reaches)


def _cells_near(spec: GridSpec, a: FloatArray, b: FloatArray, eps: float = 1e-9
                ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Rows and columns of every cell holding a point within `eps` (on each axis) of the
    segment a → b: the cells each of the four copies of it shifted by (±eps, ±eps) crosses
    (at and between its grid-line crossings), which hold its ends' eps-squares too."""
    origin = np.asarray(spec.origin, dtype=float)
    g0, g1 = (a - origin) / spec.cell, (b - origin) / spec.cell        # in cells
    e = eps / spec.cell
    rows, cols = [], []
    for shift in ((-e, -e), (-e, e), (e, -e), (e, e)):
        p0, d = g0 + shift, g1 - g0
        ts = [np.array([0.0, 1.0])]
        for axis in (0, 1):
            if d[axis] != 0.0:
                lo, hi = sorted((p0[axis], p0[axis] + d[axis]))
                ts.append((np.arange(np.ceil(lo), np.floor(hi) + 1.0) - p0[axis]) / d[axis])
        t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
        at = p0 + np.concatenate([t, 0.5 * (t[:-1] + t[1:])])[:, None] * d
        cols.append(np.floor(at[:, 0]).astype(np.intp))
        rows.append(np.floor(at[:, 1]).astype(np.intp))
    return np.concatenate(rows), np.concatenate(cols)


def _surely_clear(safe: BoolArray, spec: GridSpec, a: FloatArray, b: FloatArray) -> bool:
    """Every cell near the segment a → b (`_cells_near`) is in the grid and safe: then every
    sample `_segments_clear` takes on it, at any spacing, is safe."""
    rows, cols = _cells_near(spec, a, b)
    ny, nx = spec.shape
    inside = (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)
    return bool(inside.all() and safe[rows, cols].all())


def _straight_to_nearest(safe: BoolArray, spec: GridSpec, coarse: BoolArray,
                         start: tuple[int, int], cell: float, s: FloatArray, g: FloatArray
                         ) -> Path | None:
    """`plan_path`'s answer without the search when it is one straight move: the search's
    target is the coarse cell of the start's component (its reachable set) nearest to g
    (first in row order), and when g is not safely reachable from the target's centre and
    the segment s → centre is clear at any spacing (`_surely_clear`), the shortening keeps
    that segment alone whatever chain the search found. None when that does not hold."""
    labels, _ = ndimage.label(coarse, structure=np.ones((3, 3), dtype=bool))
    ci, cj = np.nonzero(labels == labels[start])
    centres = np.column_stack([spec.origin[0] + (cj + 0.5) * cell,
                               spec.origin[1] + (ci + 0.5) * cell])
    k = int(np.argmin(np.round(np.hypot(*(centres - g).T), 9)))
    if (ci[k], cj[k]) == start:
        return None
    end = centres[k]
    if segment_clear(safe, spec, end, g) or not _surely_clear(safe, spec, s, end):
        return None
    return Path(np.vstack([s, end]), False)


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
    """Line-of-sight shortening: from each kept vertex jump to the farthest visible one.

    The later vertices are tried farthest first, in batches that double, until one is
    visible; every segment is sampled as when all later vertices are tested at once (the
    spacing follows the longest of them), so the same vertex is found."""
    keep = [0]
    while keep[-1] < len(pts) - 1:
        i = keep[-1]
        later = pts[i + 1:]
        n = int(np.ceil(np.hypot(*(later - pts[i]).T).max() / (0.25 * spec.cell))) + 2
        end, size, jump = len(later), 1, 0   # consecutive vertices are connected: 0 at worst
        while end > 1:
            start = max(end - size, 1)
            visible = _segments_clear(safe, spec, np.repeat(pts[i:i + 1], end - start, 0),
                                      later[start:end], samples=n)
            if visible.any():
                jump = start + int(np.flatnonzero(visible).max())
                break
            end, size = start, 2 * size
        keep.append(i + 1 + jump)
    return pts[keep]
