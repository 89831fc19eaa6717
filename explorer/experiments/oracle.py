"""The physical bound on exploration: the shortest sensor path that reaches X % coverage.

With perfect echoes, a measurement at p reports the true nearest-edge distance d(p), and the
best any grid can do is label the disk of radius d(p) around p in-plate (the ISM of eq. 3.7
marks cells closer than d* as free). The coverage of a path is therefore bounded by the area
of the union of these disks over the measurements at arc length s = 0, Δ, 2Δ, … along it
(the start included), divided by the plate area; c_X is the arc length of the first
measurement at which it reaches X (first sample, as
`explorer.experiments.metrics.distance_to_coverage`). `oracle_bounds` searches polylines from
the start for the shortest c_X; no strategy that measures every Δ can do better on the same
plate, up to the search being a heuristic one (an upper estimate; see docs/decisions.md).

The runs are scored on the occupancy grid, whose ISM (eq. 3.7) leaves a cell near d* close
to 0.5, so one disk is labelled in-plate only where several measurements overlap.
`grid_bounds` gives c_X of the bound's paths on that grid with true distances: what those
paths give on the grid the runs are scored on.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import differential_evolution, minimize
from scipy.stats import qmc

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, as_points, plate_to_world
from ugw_slam.evaluation.coverage import coverage
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import occupancy_grid
from ugw_slam.simulation.dataset import true_plate

FloatArray = NDArray[np.float64]

#: a path that never reaches X costs the length cap plus this much per unit of shortfall [m]
SHORTFALL_PENALTY_M = 10.0
#: penalty on waypoints closer than the margin to an edge [m per m of violation]
MARGIN_PENALTY = 100.0
#: differential-evolution population (per dimension) and generations per waypoint count
DE_POPSIZE = 7
DE_MAXITER = 25
#: sampled path length after the first solution: this factor times its c_X
LENGTH_CAP_FACTOR = 1.15
#: Nelder–Mead evaluations of the final polish on the fine raster
POLISH_MAXFEV = 200
#: coverage levels the bound is computed for by default (c70, c80, c83 of the tables, c90)
ORACLE_TARGETS: tuple[float, ...] = (0.7, 0.8, 0.83, 0.9)


class DiskCoverageRaster:
    """Raster of a known plate that scores paths by the union of true-radius disks.

    The raster is the plate's bounding box in cells; cells whose centre lies outside the
    plate are never counted. The test |c − p|² ≤ d(p)² separates into an x part (K, nx) and
    a y part (K, ny) broadcast to (ny, nx, K): plain numpy, no BLAS threads.
    """

    def __init__(self, plate: Plate, cell: float = 0.01, dtype: type = np.float64) -> None:
        if not (np.isfinite(cell) and cell > 0):
            raise GeometryError(f"oracle raster cell must be positive, got {cell!r}")
        x0, y0, x1, y1 = plate.bounds
        self._xs = x0 + (np.arange(int(np.ceil((x1 - x0) / cell))) + 0.5) * cell
        self._ys = y0 + (np.arange(int(np.ceil((y1 - y0) / cell))) + 0.5) * cell
        gx, gy = np.meshgrid(self._xs, self._ys)
        box = np.stack([gx.ravel(), gy.ravel()], axis=1)
        self._inside = plate.contains(box)
        if not self._inside.any():
            raise GeometryError(f"oracle raster: no cell of size {cell} m inside the plate")
        self.plate = plate
        self.cell = float(cell)
        self.centers = box[self._inside]
        self._dtype = dtype
        r, theta = plate.lines
        self._edge_r = r
        self._edge_n = np.stack([np.cos(theta), np.sin(theta)])  # (2, K) outward normals

    @property
    def n_cells(self) -> int:
        return len(self.centers)

    def edge_distance(self, points: FloatArray) -> FloatArray:
        """True nearest-edge distance d(p) = min_k r_k − p·n_k (positive inside)."""
        return (self._edge_r[None, :] - points[:, :1] * self._edge_n[0]
                - points[:, 1:] * self._edge_n[1]).min(axis=1)

    def trace(self, points: ArrayLike) -> FloatArray:
        """Coverage after each measurement: area of ∪_{j≤k} disk(p_j, d(p_j)) / plate area.

        One broadcast over all cells and the K measurements; the first measurement covering
        each cell gives the whole coverage-vs-distance trace at once."""
        p = as_points(points, "measurement points")
        d = np.maximum(self.edge_distance(p), 0.0)
        ex = ((self._xs[:, None] - p[:, 0]) ** 2 - d * d).astype(self._dtype)  # (nx, K)
        ey = ((self._ys[:, None] - p[:, 1]) ** 2).astype(self._dtype)  # (ny, K)
        covered = (ey[:, None, :] + ex[None, :, :] <= 0.0).reshape(-1, len(p))
        first = np.argmax(covered, axis=1)
        hit = covered[np.arange(len(first)), first] & self._inside
        return np.cumsum(np.bincount(first[hit], minlength=len(p))) / self.n_cells


def sample_polyline(vertices: ArrayLike, step: float,
                    max_length: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Measurement arc lengths s = 0, Δ, 2Δ, … and points along a polyline (up to max_length)."""
    v = as_points(vertices, "polyline vertices")
    seg = np.hypot(*np.diff(v, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = cum[-1] if max_length is None else min(cum[-1], max_length)
    s = np.arange(0.0, length + 1e-9, step)
    pts = np.stack([np.interp(s, cum, v[:, 0]), np.interp(s, cum, v[:, 1])], axis=1)
    return s, pts


def first_crossing(trace: FloatArray, target: float) -> int | None:
    """Index of the first sample with trace ≥ target, or None."""
    reached = np.flatnonzero(trace >= target)
    return int(reached[0]) if len(reached) else None


@dataclass(frozen=True)
class OracleResult:
    """The bound for one target coverage: its path, c_X and how it was found."""

    target: float
    distance_m: float | None  # first-sample c_X (None: not reached within the length cap)
    distance_interpolated_m: float | None  # c_X interpolated between the bracketing samples
    coverage: float  # coverage at distance_m (or at the cap)
    waypoints: FloatArray  # (k, 2), world frame, excluding the start
    start: FloatArray  # (2,)
    margin: float
    evaluations: int

    def to_json(self) -> dict:
        return {"target": self.target, "distance_m": self.distance_m,
                "distance_interpolated_m": self.distance_interpolated_m,
                "coverage": self.coverage, "start": self.start.tolist(),
                "waypoints": self.waypoints.tolist(), "margin_m": self.margin,
                "evaluations": self.evaluations}


class _Objective:
    """Surrogate c_X of a polyline: interpolated crossing, shortfall and margin penalties."""

    def __init__(self, raster: DiskCoverageRaster, start: FloatArray, target: float,
                 step: float, margin: float, max_length: float) -> None:
        self.raster, self.start, self.target = raster, start, target
        self.step, self.margin, self.max_length = step, margin, max_length
        self.evaluations = 0

    def crossing(self, flat: FloatArray) -> tuple[int | None, FloatArray, FloatArray]:
        s, pts = sample_polyline(np.vstack([self.start, flat.reshape(-1, 2)]), self.step,
                                 self.max_length)
        tr = self.raster.trace(pts)
        return first_crossing(tr, self.target), s, tr

    def __call__(self, flat: FloatArray) -> float:
        self.evaluations += 1
        violation = np.maximum(self.margin - self.raster.edge_distance(flat.reshape(-1, 2)),
                               0.0).sum()
        k, s, tr = self.crossing(flat)
        if k is None:
            cost = self.max_length + SHORTFALL_PENALTY_M * (self.target - tr[-1])
        else:
            cost = _interpolated(k, s, tr, self.target)
        return float(cost + MARGIN_PENALTY * violation)


def _interpolated(k: int, s: FloatArray, tr: FloatArray, target: float) -> float:
    if k == 0:
        return 0.0
    frac = (target - tr[k - 1]) / max(tr[k] - tr[k - 1], 1e-12)
    return float(s[k - 1] + frac * (s[k] - s[k - 1]))


def _with_waypoints(flat: FloatArray, start: FloatArray, k: int) -> FloatArray:
    """The same polyline with (at least) k waypoints, its last leg split in halves."""
    v = np.vstack([start, flat.reshape(-1, 2)])
    while len(v) - 1 < k:
        v = np.vstack([v[:-1], 0.5 * (v[-2] + v[-1]), v[-1]])
    return v[1:].ravel()


def _cut(result: OracleResult, step: float) -> FloatArray:
    """Waypoints of a bound's path up to the measurement where it reached its target."""
    v = np.vstack([result.start, result.waypoints])
    if result.distance_m is None:
        return v[1:].ravel()
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(v, axis=0).T))])
    keep = v[1:][cum[1:] < result.distance_m]
    _, end = sample_polyline(v, step, result.distance_m)
    return np.vstack([keep, end[-1:]]).ravel()


def _search(coarse: DiskCoverageRaster, fine: DiskCoverageRaster, start: FloatArray,
            target: float, prefix: FloatArray, *, margin: float, step: float,
            max_length: float, max_waypoints: int, seed: int) -> OracleResult:
    """Coarse-to-fine search of the shortest polyline reaching `target`.

    Starting from the waypoints `prefix` (empty, or the path of a lower target cut where it
    reached that target), stage k adds a waypoint up to max_waypoints: seeded differential
    evolution (scipy.optimize.differential_evolution, Latin-hypercube population) on the
    coarse raster (twice the fine cell) over the last two waypoints (the only one for k = 1),
    the earlier ones fixed, the population holding stage k − 1's path with its last leg
    split. Then a Nelder–Mead polish of all waypoints on the fine raster.
    """
    x0, y0, x1, y1 = coarse.plate.bounds
    box = np.array([(x0 + margin, x1 - margin), (y0 + margin, y1 - margin)])
    evaluations = 0
    best = prefix
    m = len(prefix) // 2
    for k in range(m + 1, max_waypoints + 1) if m < max_waypoints else [m]:
        free = min(k, 2)
        fixed = best.reshape(-1, 2)[: k - free].ravel()
        obj = _Objective(coarse, start, target, step, margin, max_length)
        lo, hi = np.tile(box[:, 0], free), np.tile(box[:, 1], free)
        pop = lo + qmc.LatinHypercube(d=2 * free, seed=seed + k).random(
            DE_POPSIZE * 2 * free) * (hi - lo)
        if m > 0 or k > 1:
            pop[0] = np.clip(_with_waypoints(best, start, k)[2 * (k - free):], lo, hi)
        res = differential_evolution(lambda x: obj(np.concatenate([fixed, x])),  # noqa: B023
                                     list(zip(lo, hi, strict=True)), seed=seed + k,
                                     maxiter=DE_MAXITER, tol=1e-3, mutation=(0.5, 1.0),
                                     recombination=0.9, polish=False, init=pop)
        evaluations += obj.evaluations
        best = np.concatenate([fixed, res.x])  # never worse than stage k − 1 (seed member)
        if res.fun < max_length:
            # measurements past the best c_X found so far cannot matter: shorten the cap
            max_length = min(max_length, LENGTH_CAP_FACTOR * res.fun + 2.0 * step)
    obj = _Objective(fine, start, target, step, margin, max_length)
    pol = minimize(obj, best, method="Nelder-Mead",
                   options={"maxfev": POLISH_MAXFEV, "xatol": 1e-3, "fatol": 1e-4})
    evaluations += obj.evaluations
    clear = bool(np.all(fine.edge_distance(pol.x.reshape(-1, 2)) >= margin))
    way = pol.x if clear and pol.fun <= obj(best) else best
    k, s, tr = obj.crossing(way)
    return OracleResult(target=float(target), distance_m=None if k is None else float(s[k]),
                        distance_interpolated_m=(None if k is None
                                                 else _interpolated(k, s, tr, target)),
                        coverage=float(tr[-1] if k is None else tr[k]),
                        waypoints=way.reshape(-1, 2), start=start, margin=float(margin),
                        evaluations=evaluations)


@functools.lru_cache(maxsize=32)
def _cached(corners: tuple[tuple[float, float], ...], start: tuple[float, float],
            targets: tuple[float, ...], margin: float, step: float, cell: float,
            max_waypoints: int, seed: int) -> dict[float, OracleResult]:
    plate = Plate(np.array(corners))
    coarse = DiskCoverageRaster(plate, 2.0 * cell, np.float32)
    fine = DiskCoverageRaster(plate, cell)
    p0 = np.array(start)
    x0, y0, x1, y1 = plate.bounds
    out: dict[float, OracleResult] = {}
    lower: OracleResult | None = None
    for t in sorted(targets):
        prefixes = [np.empty(0)] + ([] if lower is None else [_cut(lower, step)])
        cap = x1 - x0 + y1 - y0
        found: list[OracleResult] = []
        for _ in range(3):  # widen the length cap if nothing within it reaches the target
            found = [_search(coarse, fine, p0, t, w, margin=margin, step=step, max_length=cap,
                             max_waypoints=max_waypoints, seed=seed) for w in prefixes]
            if any(r.distance_m is not None for r in found):
                break
            cap *= 2.0
        res = min(found, key=lambda r: (r.distance_m is None, r.distance_m or 0.0,
                                        r.distance_interpolated_m or 0.0, -r.coverage))
        res = replace(res, evaluations=sum(r.evaluations for r in found))
        out[t] = lower = res
    return {t: out[t] for t in targets}


def oracle_bounds(plate: Plate, start: ArrayLike,
                  targets: tuple[float, ...] = ORACLE_TARGETS, *, margin: float = 0.15,
                  measure_step: float = 0.02, cell: float = 0.01, max_waypoints: int = 4,
                  seed: int = 0) -> dict[float, OracleResult]:
    """Shortest paths from `start` (world frame) whose disk-union coverage reaches each target.

    Paths are polylines start → w_1 → … → w_k, k = 1 … `max_waypoints`, with every waypoint
    at least `margin` from every edge; the plate is convex, so the whole polyline then keeps
    that margin. The default margin is ρ (config.explorer.rho = 15 cm), the same clearance
    the strategies demand of their goals; pass 0.05 for the hard safety limit instead.
    The search (`_search`, coarse to fine, seeded, deterministic) adds waypoints one at a
    time. Targets are solved in increasing order; each is searched from scratch and also
    continued from the lower target's path cut where that one reached its target, and the
    shorter result wins. The objective is c_X interpolated linearly between the two samples
    that bracket X (a continuous surrogate, also reported); the bound is the first-sample
    c_X of the polished path on the fine raster. Cached per (plate, start, targets,
    settings) within the process.
    """
    targets = tuple(float(t) for t in targets)
    if not targets or not all(0.0 < t <= 1.0 for t in targets):
        raise GeometryError(f"oracle target coverages must be in (0, 1], got {targets!r}")
    if not margin >= 0.0:
        raise GeometryError(f"oracle margin must be >= 0, got {margin!r}")
    if not measure_step > 0.0:
        raise GeometryError(f"oracle measure_step must be > 0, got {measure_step!r}")
    if not (isinstance(max_waypoints, int) and max_waypoints >= 1):
        raise GeometryError(f"oracle max_waypoints must be an int >= 1, got {max_waypoints!r}")
    p = as_points(start, "oracle start")[0]
    if plate.signed_distance(p)[0] < 0.0:
        raise GeometryError(f"oracle start ({p[0]:.3f}, {p[1]:.3f}) m lies outside the plate")
    if plate.signed_distance(p)[0] < margin:
        raise GeometryError(f"oracle start ({p[0]:.3f}, {p[1]:.3f}) m is closer than the margin "
                            f"{margin} m to an edge")
    corners = tuple((float(x), float(y)) for x, y in plate.corners)
    return _cached(corners, (float(p[0]), float(p[1])), targets, float(margin),
                   float(measure_step), float(cell), max_waypoints, seed)


def oracle_distance(plate: Plate, start: ArrayLike, target: float,
                    **kwargs: Any) -> OracleResult:
    """The bound for one target (see `oracle_bounds` for the keyword arguments)."""
    return oracle_bounds(plate, start, (target,), **kwargs)[float(target)]


def grid_trace(plate: Plate, points: ArrayLike, config: Config) -> FloatArray:
    """Coverage after each measurement at `points` (world frame) on the occupancy grid of
    ch. 3 (the grid the runs are scored on, `config.mapping`) fed the true nearest-edge
    distance: the first point is measured `explorer.bootstrap_measurements` times, as the
    loop's start. The ISM leaves a cell near d* close to 0.5 (eq. 3.7), so a disk is
    labelled in-plate only where a few measurements overlap, and the trace lags the disk
    union (`DiskCoverageRaster.trace`) of the same points."""
    p = as_points(points, "measurement points")
    x0, y0, x1, y1 = plate.bounds
    cell = config.mapping.cell_size
    spec = GridSpec((x0, y0), cell, (int(np.ceil((y1 - y0) / cell)),
                                     int(np.ceil((x1 - x0) / cell))))
    grid = occupancy_grid(spec, config.mapping)
    d = np.maximum(plate.signed_distance(p), 0.0)
    repeats = np.ones(len(p), dtype=int)
    repeats[0] = config.explorer.bootstrap_measurements
    out = np.zeros(len(p))
    for k in range(len(p)):
        for _ in range(repeats[k]):
            grid.update(p[k], float(d[k]))
        out[k] = coverage(grid.in_plate, spec, plate)[0]
    return out


def grid_bounds(config: Config, bound: dict[float, OracleResult]) -> dict[float, float | None]:
    """c_X on the occupancy grid (`grid_trace`) along the bound's paths: for each target,
    the first measurement at which the grid reaches it along any of the paths found for
    the targets (each sampled every explorer.measure_step from the start); None when none
    does. An upper estimate of the grid's own bound: a path searched for the grid might do
    better, but the disk bound's paths already follow the plate's medial axis."""
    if not bound:
        return {}
    plate = true_plate(config)
    step = config.explorer.measure_step
    traces = []
    for res in bound.values():
        s, pts = sample_polyline(np.vstack([res.start, res.waypoints]), step)
        traces.append((s, grid_trace(plate, pts, config)))
    out: dict[float, float | None] = {}
    for t in bound:
        hits = [float(s[k]) for s, tr in traces if (k := first_crossing(tr, t)) is not None]
        out[t] = min(hits) if hits else None
    return out


def oracle_from_config(config: Config, targets: tuple[float, ...] = ORACLE_TARGETS, *,
                       margin: float | None = None) -> dict[float, OracleResult]:
    """The bound on the configured plate and start, for each target.

    The margin defaults to ρ, or to the start's own clearance when that is smaller (the
    sensor cannot be required to keep more than it starts with).
    """
    pc = config.plate
    plate = true_plate(config)
    start = plate_to_world([[config.explorer.start_x, config.explorer.start_y]],
                           np.deg2rad(pc.angle_deg), (pc.x0, pc.y0))[0]
    if margin is None:
        margin = min(config.explorer.rho, max(float(plate.signed_distance(start)[0]), 0.0))
    return oracle_bounds(plate, start, tuple(targets), margin=margin,
                         measure_step=config.explorer.measure_step,
                         cell=config.mapping.cell_size)
