"""The exploration loop in simulation (thesis sec. 3.1.5-3.1.7, Algorithm 2; paper III.E).

Wiring only: a pulse-echo simulator and the sensing pipeline make an echo observation, the
plate mapper folds it into the grids and the estimate M̂, the strategy picks a goal among the
valid frontier points, the motion layer plans a safe sensor path and the robot drives it.

- A measurement is taken every Δ = explorer.measure_step of sensor travel.
- After every measurement the goal is re-checked (repetitive re-checking): the loop replans
  when the goal is reached, when it is no longer valid (radius grid below ρ or no longer
  in-plate), when the remaining path has left the safe region, and, for multi-step
  strategies, after s_exp of travel since the last plan.
- The run stops when no valid candidate is left ("no_valid_frontier", sec. 3.1.6), or at the
  hard path-length limit explorer.max_distance ("max_distance"). A candidate is a frontier
  point that passes ValidPoints (R ≥ ρ) and can be approached: some safe motion brings the
  sensor at least one cell closer to it (a goal for which path planning still fails is set
  aside for the rest of the run). When the sensor stands at the safety margin, the points
  within 2ρ that no safe motion brings closer are set aside for good: it has come as close
  to them as it may (without that, they would be chosen again from elsewhere).
  `unreachable_frontiers` counts the points valid by the radius criterion but not
  approachable or set aside when the run stopped. A sensor that has left the true
  plate (a failure of the safety layer, e.g. after a wrong first echo) ends the run with
  "sensor_off_plate" instead of a measurement.

All geometry is in the world frame; the start is given in the plate frame. Distances are
sensor path lengths. The result is a deterministic function of the configuration.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from explorer.frontiers import Frontiers, extract_frontiers, point_is_valid
from explorer.motion import (
    ClearanceGrid,
    Path,
    approachable,
    path_clear,
    plan_path,
    safe_cells,
)
from explorer.robot import PoseSource, Robot, make_robot
from explorer.strategies import PlanningContext, Strategy, make_strategy
from ugw_slam.config import Config
from ugw_slam.errors import ConfigError, UgwError
from ugw_slam.geometry import Plate, plate_to_world
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.observation import EchoObservation

FloatArray = NDArray[np.float64]

STOP_NO_VALID = "no_valid_frontier"
STOP_MAX_DISTANCE = "max_distance"
STOP_OFF_PLATE = "sensor_off_plate"


@dataclass
class ExplorationResult:
    """One exploration run; lists hold one entry per measurement (world frame)."""

    strategy: str
    grid: str
    backend: str
    seed: int
    plate_true: Plate
    plate_estimate: Plate | None
    distance_m: list[float]
    coverage: list[float]
    error_coverage: list[float]
    sensor_xy: list[list[float]]
    echo_m: list[float | None]
    min_edge_distance_m: float
    stopped_because: str
    steps: int
    robot: str = "particle"
    replans: int = 0
    echoes_rejected: int = 0
    unreachable_frontiers: int = 0

    def to_json(self) -> dict[str, Any]:
        """The result.json schema of DESIGN.md (plus robot and replans)."""
        return {
            "strategy": self.strategy, "grid": self.grid, "backend": self.backend,
            "seed": self.seed, "robot": self.robot,
            "plate_true": self.plate_true.to_json(),
            "plate_estimate": (self.plate_estimate.to_json() if self.plate_estimate is not None
                               else {"corners": None}),
            "trace": {"distance_m": self.distance_m, "coverage": self.coverage,
                      "error_coverage": self.error_coverage, "sensor_xy": self.sensor_xy,
                      "echo_m": self.echo_m},
            "min_edge_distance_m": self.min_edge_distance_m,
            "distance_m": self.distance_m[-1] if self.distance_m else 0.0,
            "coverage": self.coverage[-1] if self.coverage else 0.0,
            "steps": self.steps, "stopped_because": self.stopped_because,
            "replans": self.replans, "echoes_rejected": self.echoes_rejected,
            "unreachable_frontiers": self.unreachable_frontiers,
        }


@dataclass
class LoopState:
    """What an observer (plots, GIF) may read after each measurement; do not mutate."""

    spec: GridSpec
    plate_true: Plate
    mapper: Any
    step: int = 0
    distance: float = 0.0
    plate_estimate: Plate | None = None
    goal: FloatArray | None = None
    waypoints: list[FloatArray] = field(default_factory=list)
    trajectory: list[list[float]] = field(default_factory=list)
    coverage: float = 0.0
    frontiers: Frontiers | None = None
    set_aside: NDArray[np.bool_] | None = None   # frontier cells set aside as unreachable


def true_plate(config: Config) -> Plate:
    """The simulated plate in the world frame."""
    p = config.plate
    return Plate.rectangle(p.width, p.height, np.deg2rad(p.angle_deg), (p.x0, p.y0))


def start_position(config: Config) -> FloatArray:
    """explorer.start_x/start_y (plate frame) → world frame."""
    p = config.plate
    return plate_to_world([[config.explorer.start_x, config.explorer.start_y]],
                          np.deg2rad(p.angle_deg), (p.x0, p.y0))[0]


def exploration_grid(config: Config, plate: Plate, start: FloatArray) -> GridSpec:
    """Grid around the start (GridSpec.around); ConfigError if the plate does not fit."""
    half = config.explorer.grid_half_extent or config.mapping.grid_margin
    spec = GridSpec.around(start, half, config.mapping.cell_size)
    needed = float(np.abs(plate.corners - start).max()) + 2 * config.mapping.cell_size
    if needed > half:
        raise ConfigError(f"explorer.grid_half_extent: the plate reaches {needed:.2f} m from "
                          f"the start but the grid half side is {half:.2f} m; set "
                          f"explorer.grid_half_extent >= {np.ceil(needed * 10) / 10:.1f}")
    return spec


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


def _unknown(mapper: Any, threshold: float) -> NDArray[np.bool_]:
    """Cells neither labelled in-plate nor known to be outside."""
    return ~mapper.in_plate & (mapper.probability <= threshold)


class ExplorationRun:
    """The wiring and state of one run: build it from a config, then call `run` once
    (`run_exploration` does both); its parts (mapper, clearance, strategy) stay readable."""

    def __init__(self, config: Config, observer: Callable[[LoopState], None] | None,
                 strategy: Strategy | None) -> None:
        from ugw_slam.mapping.mapper import PlateMapper
        from ugw_slam.sensing import SensingPipeline
        from ugw_slam.simulator import PulseEchoSimulator

        if config.backend.kind != "ground-truth":
            raise UgwError(f"backend.kind = {config.backend.kind!r}: not yet available in the "
                           "exploration loop (only 'ground-truth' works for now)")
        self.config = config
        ex = config.explorer
        self.plate = true_plate(config)
        start = start_position(config)
        if not self.plate.contains(start[None, :], margin=0.0)[0]:
            raise ConfigError(f"explorer.start_x/start_y: ({ex.start_x}, {ex.start_y}) m is "
                              "not on the plate")
        self.spec = exploration_grid(config, self.plate, start)
        seeds = np.random.SeedSequence(config.seed).spawn(4)
        self.sim_rng, self.robot_rng, self.pose_rng, self.plan_rng = (
            np.random.default_rng(s) for s in seeds)
        self.simulator = PulseEchoSimulator.from_config(config, self.plate)
        self.pipeline = SensingPipeline.from_config(config)
        self.mapper = PlateMapper(config, self.spec, grid=ex.grid)
        x, y = self.spec.centers()
        # coverage as in ugw_slam.mapping.coverage, with the true-plate cell mask computed once
        self.inside_true = self.plate.contains(np.column_stack([x.ravel(), y.ravel()]))
        self.inside_true = self.inside_true.reshape(self.spec.shape)
        self.cell_share = self.spec.cell**2 / self.plate.area
        self.clearance = ClearanceGrid(self.spec, tolerance=ex.echo_tolerance)
        self.strategy = strategy if strategy is not None else make_strategy(ex.strategy, ex)
        centre = self.plate.corners.mean(axis=0)
        yaw = float(np.arctan2(*(centre - start)[::-1]))
        self.robot: Robot = make_robot(config.robot, start, yaw)
        self.pose_source = PoseSource(self.robot, config.robot.pose_noise)
        self.blacklist = np.zeros(self.spec.shape, dtype=bool)
        self.observer = observer
        self.state = LoopState(self.spec, self.plate, self.mapper, set_aside=self.blacklist)
        self.travelled = 0.0
        self.min_edge = float(self.plate.signed_distance(self.robot.sensor_xy[None, :])[0])
        self.sensor_est = self.robot.sensor_xy
        self.trace: dict[str, list] = {"distance_m": [], "coverage": [], "error_coverage": [],
                                       "sensor_xy": [], "echo_m": []}
        self.replans = 0
        self.rejected = 0
        self.margin = safety_margin(config)
        self._safe: NDArray[np.bool_] | None = None
        self.unreachable = 0

    # -- one measurement ------------------------------------------------------------
    def measure(self) -> bool:
        """One measurement at the current pose; False if the sensor is off the plate."""
        true_xy = self.robot.sensor_xy
        if not self.plate.contains(true_xy[None, :])[0]:
            return False
        signal = self.simulator.measure(true_xy, self.sim_rng)
        raw = self.pipeline.process(signal)
        self.sensor_est = self.pose_source.sensor_xy(self.pose_rng)
        obs = self.gate(raw)
        self.mapper.update(self.sensor_est, obs)
        self.clearance.update(self.sensor_est, obs.first_echo)
        self._safe = None
        labelled = self.mapper.in_plate
        n_in = int(np.count_nonzero(labelled & self.inside_true))
        cov = n_in * self.cell_share
        err = (int(np.count_nonzero(labelled)) - n_in) * self.cell_share
        t = self.trace
        t["distance_m"].append(self.travelled)
        t["coverage"].append(float(cov))
        t["error_coverage"].append(float(err))
        t["sensor_xy"].append([float(true_xy[0]), float(true_xy[1])])
        t["echo_m"].append(None if raw.first_echo is None else float(raw.first_echo))
        st = self.state
        st.step, st.distance, st.coverage = len(t["distance_m"]), self.travelled, float(cov)
        st.trajectory = t["sensor_xy"]
        if self.observer is not None:
            self.observer(st)
        return True

    def gate(self, obs: EchoObservation) -> EchoObservation:
        """Drop a first echo that contradicts earlier ones (the edge distance is 1-Lipschitz:
        e(s) ≤ d*_k + |s − s_k|); the mapper then sees "no echo" for this measurement."""
        if obs.first_echo is None:
            return obs
        bound = self.clearance.upper_bound(self.sensor_est)
        if obs.first_echo <= bound + self.config.explorer.echo_gate:
            return obs
        self.rejected += 1
        return dataclasses.replace(obs, first_echo=None)

    def safe(self) -> NDArray[np.bool_]:
        """Cells the sensor may cross now (cached until the next measurement)."""
        if self._safe is None:
            in_plate = self.mapper.in_plate
            self._safe = safe_cells(in_plate, self.clearance.mask(self.margin, within=in_plate))
        return self._safe

    # -- planning -------------------------------------------------------------------
    def replan(self) -> tuple[FloatArray, Path] | str:
        """Algorithm 2: frontiers → valid points → strategy → safe path; or a stop reason."""
        ex = self.config.explorer
        self.replans += 1
        estimate = self.mapper.estimate()
        self.state.plate_estimate = estimate.plate if estimate is not None else None
        fr = extract_frontiers(self.mapper.in_plate, self.mapper.radius, self.spec, ex.rho,
                               _unknown(self.mapper, ex.outside_threshold))
        self.state.frontiers = fr
        candidates = fr.valid & ~self.blacklist[fr.rows, fr.cols]
        safe = self.safe()
        if candidates.any():
            idx = np.flatnonzero(candidates)
            ok = approachable(safe, self.spec, self.sensor_est, fr.xy[idx], ex.measure_step)
            candidates[idx[~ok]] = False
        self.unreachable = int(np.count_nonzero(fr.valid & ~candidates))
        while candidates.any():
            idx = np.flatnonzero(candidates)
            ctx = PlanningContext(fr.xy[idx], self.sensor_est, self.mapper.probability,
                                  self.spec, self.state.plate_estimate, self.plate)
            k = idx[self.strategy.choose(ctx, self.plan_rng)]
            path = plan_path(safe, self.spec, self.sensor_est, fr.xy[k],
                             tail=self.margin + 3 * self.spec.cell)
            if path is not None and path.length > 1e-3:
                return fr.xy[k], path
            self.blacklist[fr.rows[k], fr.cols[k]] = True
            candidates[k] = False
            self.unreachable += 1
        return STOP_NO_VALID

    def set_aside(self) -> None:
        """Standing at the safety margin, the sensor is as close as it may come to the nearby
        valid frontier points that no safe motion brings closer: those that a measurement
        from the margin has covered (radius grid below ρ_eff, the smallest first echo the
        margin lets the sensor reach, or ρ if larger) are set aside for good."""
        ex = self.config.explorer
        if self.clearance.clearance(self.sensor_est)[0] >= self.margin + 2 * ex.measure_step:
            return
        rho_eff = max(ex.rho, self.margin + ex.echo_tolerance + self.spec.cell / np.sqrt(2)
                      + ex.measure_step)
        fr = extract_frontiers(self.mapper.in_plate, self.mapper.radius, self.spec, ex.rho)
        radius = self.mapper.radius[fr.rows, fr.cols]
        near = (fr.valid & ~self.blacklist[fr.rows, fr.cols] & (radius < rho_eff)
                & (np.hypot(*(fr.xy - self.sensor_est).T) <= 2 * ex.rho))
        if not near.any():
            return
        idx = np.flatnonzero(near)
        ok = approachable(self.safe(), self.spec, self.sensor_est, fr.xy[idx],
                          3 * ex.measure_step, window=4 * ex.rho)
        self.blacklist[fr.rows[idx[~ok]], fr.cols[idx[~ok]]] = True

    # -- motion ---------------------------------------------------------------------
    def advance(self, waypoints: list[FloatArray], step: float) -> float:
        """Drive the sensor up to `step` along the waypoints; returns the travelled length."""
        moved = 0.0
        while waypoints and step - moved > 1e-6:
            m = self.robot.drive(waypoints[0], step - moved, self.robot_rng)
            self.min_edge = min(self.min_edge,
                                float(self.plate.signed_distance(m.sensor_path).min()))
            moved += m.travelled
            if np.hypot(*(self.robot.sensor_xy - waypoints[0])) < 1e-3:
                waypoints.pop(0)
            elif m.travelled < 1e-9:
                break
        return moved

    def run(self, progress: bool) -> ExplorationResult:
        from tqdm import tqdm

        ex = self.config.explorer
        bar = tqdm(total=ex.max_distance, unit="m", disable=not progress, leave=False,
                   bar_format="{desc} {n:.2f}/{total:.0f} m [{elapsed}] {postfix}")
        self.measure()
        for _ in range(ex.bootstrap_measurements - 1):
            if self.mapper.in_plate.any():
                break
            self.measure()
        stopped = ""
        need_plan, goal, waypoints, since_plan = True, None, [], 0.0
        while not stopped:
            if self.travelled >= ex.max_distance - 1e-9:
                stopped = STOP_MAX_DISTANCE
                break
            if need_plan:
                plan = self.replan()
                if isinstance(plan, str):
                    stopped = plan
                    break
                goal, path = plan
                waypoints = list(path.waypoints[1:])
                self.state.goal, self.state.waypoints = goal, waypoints
                since_plan, need_plan = 0.0, False
            moved = self.advance(waypoints, min(ex.measure_step, ex.max_distance - self.travelled))
            if moved < 1e-6:
                i, j = self.spec.index(goal)
                self.blacklist[i[0], j[0]] = True
                need_plan = True
                continue
            self.travelled += moved
            since_plan += moved
            if not self.measure():
                stopped = STOP_OFF_PLATE
                break
            bar.update(moved)
            bar.set_postfix_str(f"coverage {self.state.coverage:.1%}, "
                                f"{self.state.step} measurements", refresh=False)
            valid = point_is_valid(self.mapper.in_plate, self.mapper.radius, self.spec, ex.rho,
                                   goal)
            self.set_aside()
            clear = path_clear(self.safe(), self.spec, [self.sensor_est, *waypoints])
            need_plan = (not waypoints or not valid or not clear
                         or (self.strategy.multi_step and since_plan >= ex.s_exp - 1e-9))
        bar.close()
        estimate = self.mapper.estimate()
        t = self.trace
        return ExplorationResult(
            strategy=self.strategy.name, grid=ex.grid, backend=self.config.backend.kind,
            seed=self.config.seed, plate_true=self.plate,
            plate_estimate=estimate.plate if estimate is not None else None,
            distance_m=t["distance_m"], coverage=t["coverage"],
            error_coverage=t["error_coverage"], sensor_xy=t["sensor_xy"], echo_m=t["echo_m"],
            min_edge_distance_m=self.min_edge, stopped_because=stopped,
            steps=len(t["distance_m"]), robot=self.config.robot.kind, replans=self.replans,
            echoes_rejected=self.rejected, unreachable_frontiers=self.unreachable)


def run_exploration(config: Config, *, progress: bool = False,
                    observer: Callable[[LoopState], None] | None = None,
                    strategy: Strategy | None = None) -> ExplorationResult:
    """One autonomous exploration of the simulated plate (Algorithm 2 inside sec. 3.1.5).

    `observer` is called after every measurement with the loop's `LoopState` (for figures);
    `strategy` overrides the registered explorer.strategy (to try a new one).
    """
    return ExplorationRun(config, observer, strategy).run(progress)
