"""Frontier planning (thesis Algorithm 2, sec. 3.1.5–3.1.6): frontiers → valid points →
strategy → safe path, with the points the sensor cannot approach set aside.

- The safe region is the in-plate cells whose clearance bound keeps the safety margin
  (`safe_cells`); the margin widens with the tracker's position spread (`widen`), and a
  sensor believed just outside the safe cells goes straight back first (`_rejoin`). A
  candidate is a frontier point that passes ValidPoints (R ≥ ρ) and that some safe motion
  brings at least Δ = explorer.measure_step closer (`approachable`).
- A goal the path planner cannot serve is set aside and the strategy asked again. Standing
  at the margin, the valid points within 2ρ that no safe motion brings closer are set
  aside: the sensor is as close to them as it may come. A set-aside point is readmitted
  before the run stops when the safe region has come Δ closer to it since.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from explorer.planning.frontiers import Frontiers, extract_frontiers, point_is_valid
from explorer.planning.motion import (
    Path,
    ReachMap,
    approachable,
    path_clear,
    plan_path,
    reach_gap,
    safe_cells,
)
from explorer.planning.strategies import PlanningContext, Strategy
from ugw_slam.core.config import Config, ExplorerConfig
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.gated import GatedMaps
from ugw_slam.mapping.grid import GridSpec, regrid
from ugw_slam.mapping.rectangle import RectangleEstimate

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

STOP_NO_VALID = "no_valid_frontier"
#: the strategy's stopping rule: no route is expected to gain enough for its travel
STOP_LOW_GAIN = "gain_below_travel"
#: a disk mapped at a tracked position is taken to lie within this many times the tracker's
#: per-axis position spread σ̂ of the true one (`widen`)
POSE_SIGMAS = 3.0


def blind_range(config: Config) -> float:
    """Distance below which the sensing cannot see the first echo: the crosstalk window
    removes everything before sensing.crosstalk_window_start, and an A0 echo from an edge at
    r arrives at 2r/c_g (group velocity at the centre frequency)."""
    from ugw_slam.physics.dispersion import lamb_curves
    from ugw_slam.physics.material import Material

    curves = lamb_curves(Material.from_config(config.material), config.plate.thickness,
                         [config.signal.center_frequency])
    return float(curves.group_velocity["A0"][0]) * config.sensing.crosstalk_window_start / 2


def safety_margin(config: Config) -> float:
    """explorer.safety_margin, or by default the blind range + 1.5 cm: closer to an edge
    the nearest echo vanishes, the detector reports a farther edge and no bound holds."""
    if config.explorer.safety_margin is not None:
        return config.explorer.safety_margin
    return blind_range(config) + 0.015


@dataclass(frozen=True)
class Plan:
    """A goal and the safe sensor path to it."""

    goal: FloatArray
    path: Path


def side_votes(maps: GatedMaps, estimate: RectangleEstimate) -> FloatArray:
    """(4, 2): θ_k and the vote of each side of M̂, taken per measurement that could hear it
    (within sensing.r_max of its line) and given as a share of the strongest side's; a side
    no measurement could hear has 0."""
    mapper = maps.mapper
    at = np.asarray(mapper.positions, dtype=float).reshape(-1, 2)
    n = np.stack([np.cos(estimate.theta), np.sin(estimate.theta)], axis=1)
    in_range = np.count_nonzero(estimate.r[None, :] - at @ n.T <= maps.config.sensing.r_max,
                                axis=0)
    per = np.where(in_range > 0, estimate.votes * mapper.count / np.maximum(in_range, 1), 0.0)
    return np.column_stack([estimate.theta, per / max(float(per.max()), 1e-12)])


def planning_context(maps: GatedMaps, candidates: FloatArray, sensor_xy: FloatArray,
                     plate_estimate: Plate | None, heading: float | None,
                     echoes: FloatArray | None, votes: FloatArray | None) -> PlanningContext:
    """The one builder of `PlanningContext`: the maps' grid and beliefs, no truth."""
    return PlanningContext(candidates, sensor_xy, maps.mapper.probability, maps.spec,
                           plate_estimate, heading, echoes, votes)


class SetAside:
    """Frontier cells set aside as unreachable, with the distance from each to the sensor's
    safe component when it was set aside (for `FrontierPlanner.readmit`), on the maps'
    layout (`follow` moves them onto a grown one)."""

    def __init__(self, spec: GridSpec) -> None:
        self.spec = spec
        self.cells = np.zeros(spec.shape, dtype=bool)
        self.gap = np.full(spec.shape, np.inf)

    def follow(self, spec: GridSpec) -> None:
        """Move onto `spec` when the maps' grids have grown to it."""
        if spec != self.spec:
            self.cells = regrid(self.cells, self.spec, spec, False)
            self.gap = regrid(self.gap, self.spec, spec, np.inf)
            self.spec = spec

    def mark(self, rows: NDArray[np.intp], cols: NDArray[np.intp], gap: FloatArray) -> None:
        self.cells[rows, cols] = True
        self.gap[rows, cols] = gap


class FrontierPlanner:
    """Goals and safe paths on the maps for one run; `strategy` picks among the candidates."""

    def __init__(self, maps: GatedMaps, strategy: Strategy, explorer: ExplorerConfig,
                 margin: float, rng: np.random.Generator) -> None:
        self.maps = maps
        self.strategy = strategy
        self.ex = explorer
        self.base_margin = self.margin = margin
        self.rng = rng
        self._set_aside = SetAside(maps.spec)
        self.replans = 0
        self.unreachable = 0
        self.frontiers: Frontiers | None = None
        self.estimate: RectangleEstimate | None = None
        self.side_votes: FloatArray | None = None
        self._safe: tuple[tuple[int, float], BoolArray] | None = None
        self._rejoined: tuple[object, tuple[int, int], BoolArray, FloatArray | None] | None = None
        self._reach: tuple[BoolArray, FloatArray, ReachMap] | None = None

    @property
    def plate_estimate(self) -> Plate | None:
        """M̂ at the last replan, None before the first estimate."""
        return None if self.estimate is None else self.estimate.plate

    @property
    def spec(self) -> GridSpec:
        """The maps' layout now (it grows with the mapped area)."""
        return self.maps.spec

    @property
    def set_aside(self) -> SetAside:
        """The set-aside frontier cells, on the maps' layout now."""
        self._set_aside.follow(self.maps.spec)
        return self._set_aside

    # -- the safe region ------------------------------------------------------------------
    def widen(self, spread: float) -> None:
        """Margin = base + max(0, POSE_SIGMAS·σ̂ − explorer.echo_tolerance) for a tracker
        position spread σ̂ [m]. K holds the disks B(ŝ_k, d*_k − tolerance) of echoes mapped at
        tracked positions ŝ_k = s_k + n_k; such a disk lies in the true B(s_k, d*_k) while
        |n_k| ≤ tolerance, and beyond that K's support h(θ) in c(x) = min_θ (h(θ) − x·n(θ))
        may exceed the true one by up to |n_k| − tolerance, |n_k| ≤ 3σ̂
        (docs/decisions.md)."""
        widening = POSE_SIGMAS * float(spread) - self.ex.echo_tolerance
        self.margin = self.base_margin + max(widening, 0.0)

    def _base(self) -> BoolArray:
        """The safe cells (kept until the maps or the margin change)."""
        key = (self.maps.version, self.margin)
        if self._safe is None or self._safe[0] != key:
            in_plate = self.maps.mapper.in_plate
            self._safe = (key, safe_cells(in_plate,
                                          self.maps.clearance.mask(self.margin, within=in_plate)))
        return self._safe[1]

    def safe(self, sensor_xy: FloatArray) -> BoolArray:
        """Cells the sensor may cross now: the safe cells and its way back into them."""
        return self._rejoin(sensor_xy)[0]

    def _rejoin(self, sensor_xy: FloatArray,
                reach: int = 3) -> tuple[BoolArray, FloatArray | None]:
        """A sensor believed a few mm outside the safe cells (the estimate moved after the
        plan, or tracker noise) may go straight back to the nearest safe cell within `reach`
        cells: that line of cells counts as safe, and the cell's centre is returned as where
        every path starts (`_choose`), so the line is no way outwards (docs/decisions.md).
        Returns (safe cells with the line, its end or None when no line is needed or none is
        within reach); kept for the safe cells and the sensor's cell."""
        base = self._base()
        inside = bool(self.spec.contains(sensor_xy[None, :])[0])
        cell = (-1, -1)
        if inside:
            ii, jj = self.spec.index(sensor_xy)
            cell = (int(ii[0]), int(jj[0]))
        cached = self._rejoined
        if cached is not None and cached[0] is base and cached[1] == cell:
            return cached[2], cached[3]
        safe, target = base, None
        i, j = cell
        if inside and not base[i, j]:
            r0, c0 = max(i - reach, 0), max(j - reach, 0)
            rows, cols = np.nonzero(base[r0:i + reach + 1, c0:j + reach + 1])
            if rows.size:
                k = int(np.argmin((rows + r0 - i) ** 2 + (cols + c0 - j) ** 2))
                ti, tj = rows[k] + r0, cols[k] + c0
                n = max(abs(ti - i), abs(tj - j)) + 1
                line = np.rint(np.linspace((i, j), (ti, tj), n)).astype(int)
                safe = base.copy()
                safe[line[:, 0], line[:, 1]] = True
                target = self.spec.origin + (np.array([tj, ti]) + 0.5) * self.spec.cell
        self._rejoined = (base, cell, safe, target)
        return safe, target

    def reach(self, sensor_xy: FloatArray) -> ReachMap:
        """The sensor's safe component and nearest cells over the in-plate box (kept for the
        current safe cells and sensor position)."""
        safe = self.safe(sensor_xy)
        cached = self._reach
        if cached is None or cached[0] is not safe or not np.array_equal(cached[1], sensor_xy):
            cached = (safe, sensor_xy.copy(),
                      ReachMap(safe, self.spec, sensor_xy, self.maps.mapper.in_plate))
            self._reach = cached
        return cached[2]

    def gap(self, sensor_xy: FloatArray, points: FloatArray) -> FloatArray:
        """`reach_gap` of the points from the sensor: the kept `reach` map, or one built for
        them when they lie outside its in-plate box."""
        reach = self.reach(sensor_xy)
        if reach.covers(points):
            return reach.gap(points)
        return reach_gap(self.safe(sensor_xy), self.spec, sensor_xy, points)

    def _safe_at(self, rows: NDArray[np.intp], cols: NDArray[np.intp]) -> BoolArray:
        """`_base` at the cells (rows, cols) alone: in-plate and clear by the echo bound."""
        in_plate = self.maps.mapper.in_plate[rows, cols]
        return in_plate & self.maps.clearance.mask_at(self.margin, rows, cols)

    def path_clear(self, sensor_xy: FloatArray, waypoints: list[FloatArray]) -> bool:
        """Does the path from the sensor stay in the cells it may cross (`safe`)? Unless the
        safe cells are at hand or the sensor needs its way back into them, only the cells
        along the path are tested (after every measurement: the grids need not be built)."""
        points = [sensor_xy, *waypoints]
        if self._safe is None or self._safe[0] != (self.maps.version, self.margin):
            spec = self.spec
            if not spec.contains(sensor_xy[None, :])[0]:
                return path_clear(self._safe_at, spec, points)
            i, j = spec.index(sensor_xy)
            if self._safe_at(i, j)[0]:
                return path_clear(self._safe_at, spec, points)
        return path_clear(self.safe(sensor_xy), self.spec, points)

    # -- goals ----------------------------------------------------------------------------
    def replan(self, sensor_xy: FloatArray, heading: float | None,
               released: bool = False) -> Plan | str:
        """Algorithm 2: frontiers → valid points → strategy → safe path; or a stop reason.
        `released`: the set-aside points a small safe region can approach were let in
        once already (`_release_small`)."""
        ex, mapper = self.ex, self.maps.mapper
        self.replans += 1
        estimate = self.estimate = mapper.estimate()
        self.side_votes = None if estimate is None else side_votes(self.maps, estimate)
        fr = extract_frontiers(mapper.in_plate, mapper.radius, self.spec, ex.rho,
                               self.maps.unknown(ex.outside_threshold))
        self.frontiers = fr
        candidates = fr.valid & ~self.set_aside.cells[fr.rows, fr.cols]
        safe = self.safe(sensor_xy)
        if candidates.any():
            idx = np.flatnonzero(candidates)
            pts = fr.xy[idx]
            closer = self._closer(sensor_xy, pts)
            ok = closer >= ex.measure_step
            if not ok.any() and self._small(safe):
                ok = closer >= self.spec.cell
            # approachable: a safe motion brings it Δ closer (a cell, while the safe region
            # is small and no point is Δ-approachable: the start; docs/decisions.md)
            candidates[idx[~ok]] = False
        self.unreachable = int(np.count_nonzero(fr.valid & ~candidates))
        plan = self._choose(fr, candidates, safe, sensor_xy, heading)
        if self.strategy.exhausted:
            return STOP_LOW_GAIN
        if plan is None and self._readmit(fr, sensor_xy):
            return self.replan(sensor_xy, heading, released)
        if plan is None and not released and self._release_small(fr, safe, sensor_xy):
            return self.replan(sensor_xy, heading, True)
        return STOP_NO_VALID if plan is None else plan

    def _choose(self, fr: Frontiers, candidates: BoolArray, safe: BoolArray,
                sensor_xy: FloatArray, heading: float | None) -> Plan | None:
        """The strategy's goal among the candidates and a safe path to it; a goal the path
        planner cannot serve is set aside and the strategy asked again. A sensor outside the
        safe cells first goes back into them (`_rejoin`): the path runs through the safe
        cells alone from there."""
        echoes = self.maps.clearance.echoes()
        _, back = self._rejoin(sensor_xy)
        start, cells = (sensor_xy, safe) if back is None else (back, self._base())
        while candidates.any():
            idx = np.flatnonzero(candidates)
            ctx = planning_context(self.maps, fr.xy[idx], sensor_xy, self.plate_estimate,
                                   heading, echoes, self.side_votes)
            choice = self.strategy.choose(ctx, self.rng)
            k = idx[choice]
            path = plan_path(cells, self.spec, start, fr.xy[k],
                             tail=self.margin + 3 * self.spec.cell)
            if back is not None:   # back into the safe cells first, even if no further
                onward = back[None, :] if path is None else path.waypoints
                path = Path(np.vstack([sensor_xy, onward]), path is not None and path.reaches_goal)
            if path is not None and path.length > 1e-3:
                self.strategy.accept(ctx, choice)
                return Plan(fr.xy[k], path)
            self._mark(fr.rows[k:k + 1], fr.cols[k:k + 1], fr.xy[k:k + 1], sensor_xy)
            candidates[k] = False
            self.unreachable += 1
        return None

    def _mark(self, rows: NDArray[np.intp], cols: NDArray[np.intp], xy: FloatArray,
              sensor_xy: FloatArray) -> None:
        self.set_aside.mark(rows, cols, self.gap(sensor_xy, xy))

    def mark_goal(self, goal: FloatArray, sensor_xy: FloatArray) -> None:
        """Set the goal's cell aside (no motion brings the sensor closer to it)."""
        i, j = self.spec.index(goal)
        self._mark(i, j, goal[None, :], sensor_xy)

    def _readmit(self, fr: Frontiers, sensor_xy: FloatArray) -> bool:
        """A set-aside mark lapses when the safe component has come at least Δ closer to its
        point since; True when any did. Each lapse needs the gap to shrink by Δ, so this
        cannot cycle without new knowledge."""
        cells = self.set_aside.cells
        marked = np.flatnonzero(fr.valid & cells[fr.rows, fr.cols])
        if marked.size == 0:
            return False
        rows, cols = fr.rows[marked], fr.cols[marked]
        gap = self.gap(sensor_xy, fr.xy[marked])
        lapsed = gap < self.set_aside.gap[rows, cols] - self.ex.measure_step
        cells[rows[lapsed], cols[lapsed]] = False
        return bool(lapsed.any())

    def set_aside_near(self, sensor_xy: FloatArray) -> None:
        """Standing at the safety margin, set aside the valid points within 2ρ that a
        measurement from the margin has covered (radius grid below ρ_eff, the smallest first
        echo the margin lets the sensor reach under the bound's scale where it stands, or ρ
        if larger) and that no safe motion brings
        3Δ closer (Δ while the safe region is smaller than a disk of radius ρ: there it is
        small because little is known, not because of an edge)."""
        ex, mapper = self.ex, self.maps.mapper
        if self.maps.clearance.clearance(sensor_xy)[0] >= self.margin + 2 * ex.measure_step:
            return
        reach = (self.margin + ex.echo_tolerance) / self.maps.bound_scale_at(sensor_xy)
        rho_eff = max(ex.rho, reach + self.spec.cell / np.sqrt(2) + ex.measure_step)
        fr = extract_frontiers(mapper.in_plate, mapper.radius, self.spec, ex.rho)
        radius = mapper.radius[fr.rows, fr.cols]
        near = (fr.valid & ~self.set_aside.cells[fr.rows, fr.cols] & (radius < rho_eff)
                & (np.hypot(*(fr.xy - sensor_xy).T) <= 2 * ex.rho))
        if not near.any():
            return
        idx = np.flatnonzero(near)
        safe = self.safe(sensor_xy)
        ok = approachable(safe, self.spec, sensor_xy, fr.xy[idx],
                          (1 if self._small(safe) else 3) * ex.measure_step, window=4 * ex.rho)
        if not ok.all():
            bad = idx[~ok]
            self._mark(fr.rows[bad], fr.cols[bad], fr.xy[bad], sensor_xy)

    def _release_small(self, fr: Frontiers, safe: BoolArray, sensor_xy: FloatArray) -> bool:
        """No plan while the safe region is small: the set-aside valid points a safe motion
        brings a cell closer lose their mark (the rule of the candidates there); True when
        any did. Not under a conservative bound (bound scale < 1): the engine widens that
        first (`Explorer._relax`); released there, the points kept the sensor shuffling in
        the small region, the bound never widened, and the run went on to its cap."""
        if not self._small(safe) or self.maps.bound_scale < 1.0:
            return False
        cells = self.set_aside.cells
        marked = np.flatnonzero(fr.valid & cells[fr.rows, fr.cols])
        if marked.size == 0:
            return False
        free = marked[self._closer(sensor_xy, fr.xy[marked]) >= self.spec.cell]
        cells[fr.rows[free], fr.cols[free]] = False
        return bool(free.size)

    def _closer(self, sensor_xy: FloatArray, points: FloatArray) -> FloatArray:
        """How much closer to each point a safe motion can bring the sensor: its distance
        less the gap from the safe component (`gap`)."""
        return np.hypot(*(points - sensor_xy).T) - self.gap(sensor_xy, points)

    def _small(self, safe: BoolArray) -> bool:
        """The safe region is smaller than a disk of radius ρ: small because little is
        known yet (the start), not because of an edge."""
        return bool(np.count_nonzero(safe) * self.spec.cell**2 < np.pi * self.ex.rho**2)

    def goal_is_valid(self, goal: FloatArray) -> bool:
        """ValidPoints (R ≥ ρ, in-plate) for the current goal: repetitive re-checking."""
        mapper = self.maps.mapper
        return bool(point_is_valid(mapper.in_plate, mapper.radius, self.spec, self.ex.rho, goal))

    def stops_short(self, goal: FloatArray, sensor_xy: FloatArray) -> bool:
        """No safe motion brings the sensor Δ closer to the goal (a path that ends short)."""
        distance = float(np.hypot(*(goal - sensor_xy)))
        return distance - self.gap(sensor_xy, goal[None, :])[0] < self.ex.measure_step
