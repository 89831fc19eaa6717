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
  "sensor_off_plate" instead of a measurement. An acquisition that still fails
  (HardwareError) after ACQUISITION_RETRIES more attempts ends it with "acquisition_fault".

All geometry is in the world frame; the start is given in the plate frame. Distances are
sensor path lengths. The result is a deterministic function of the configuration.

SLAM mode (backend.kind ≠ ground-truth: dead-reckoning, factor-graph, ekf). There is no
tracker: the robot reports drifting wheel odometry (`WheelOdometry`, explorer/sim/robot.py) and
the pose backend (ugw_slam.estimation) turns the odometry increment and the first echo of
each measurement (and the second one, with backend.further_echoes) into pose estimates,
starting from the known start pose. Everything that decides (mapper, clearance bound, echo
gate, frontiers, strategy, path planning) sees only the backend's current estimate; the
robot executes the planned motion relative to where it believes it is, so its true path is
the plan moved by the estimate's error. The beamforming rectangle seeds the backend's plate
landmark once `PlateStability` holds, and whenever the smoothed trajectory moves by more
than backend.rebuild_tolerance (`trajectory_moved`) or the echo gate took an echo back, the
mapper and the clearance bound are rebuilt from the stored measurements at the backend's
current sensor positions, replaying the gate's decisions (an echo it retracted or whose
vote it took leaves the maps too). Coverage, min_edge_distance_m and trace.sensor_xy use
the true poses; the result adds the estimated and true trajectories and the SLAM errors
(`slam_errors`: world frame and after SE(2) alignment).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from explorer.engine.safeguard import Safeguard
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
from explorer.planning.strategies import PlanningContext, Strategy, make_strategy, replan_distance
from explorer.sim.robot import PoseSource, Robot, WheelOdometry, make_robot
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, HardwareError
from ugw_slam.core.geometry import Plate, plate_to_world, rotation, sensor_position
from ugw_slam.estimation import make_backend
from ugw_slam.estimation.base import PlateStability, heard_echoes
from ugw_slam.evaluation.trajectory import max_corner_error, slam_errors, trajectory_moved
from ugw_slam.mapping.clearance import ClearanceGrid, Verdict, start_order
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

STOP_NO_VALID = "no_valid_frontier"
#: before a stop for want of a valid frontier, measurements taken again in place when an echo
#: was rejected (dropped, or it retracted disks) since the last plan: a too-short echo takes
#: back the newest disks of the hull, and the safe region it leaves may hold no way on (with
#: 10 % too-short echoes, 1 of 12 runs stopped so at the start, at 6 % coverage)
RECHECKS = 3
STOP_MAX_DISTANCE = "max_distance"
STOP_OFF_PLATE = "sensor_off_plate"
STOP_OFF_GRID = "estimate_off_grid"
STOP_ACQUISITION = "acquisition_fault"
#: a failed acquisition (HardwareError) is tried again this many times before the run stops
ACQUISITION_RETRIES = 3
#: the backend's odometry heading std per step is this many times the simulated one for
#: backends without a bias model (EKF, factor graph with backend.odometry_bias false): the
#: simulated heading error is a per-run bias (correlated over the run), which independent
#: per-step factors with the nominal std would trust far too much. The factor graph with its
#: bias variable uses the nominal std (10 runs, world ATE of the runs that explored: 1.3 cm;
#: 2.8 cm with 10× and no bias variable; with the bias variable and 10× one run left the
#: plate, the inflated per-step noise swamping what the odometry says about the bias)
ODOMETRY_INFLATION = 10.0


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
    # SLAM mode only: (N, 3) estimated and true robot poses at the measurements, the SLAM
    # errors of `slam_errors`, the numbers of map rebuilds and of landmark re-seedings
    trajectory_estimate: list[list[float]] | None = None
    trajectory_true: list[list[float]] | None = None
    slam: dict[str, float] | None = None
    rebuilds: int = 0
    reseeds: int = 0

    def to_json(self) -> dict[str, Any]:
        """The result.json schema of DESIGN.md (plus robot and replans); SLAM runs add
        ate_rmse_m and max_corner_error_m (world frame, the targets), their SE(2)-aligned
        values, and the estimated and true trajectories."""
        out = {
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
        if self.slam is not None:
            out.update({
                "ate_rmse_m": self.slam["ate_raw_m"],
                "max_corner_error_m": _finite_or_none(self.slam["corner_raw_m"]),
                "ate_rmse_aligned_m": self.slam["ate_m"],
                "max_corner_error_aligned_m": _finite_or_none(self.slam["corner_m"]),
                "map_rebuilds": self.rebuilds, "landmark_reseeds": self.reseeds,
                "trajectory": {"frame": "world", "pose": "robot (x, y, yaw)",
                               "estimate": self.trajectory_estimate,
                               "true": self.trajectory_true}})
        return out


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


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
        from ugw_slam.sensing.pipeline import SensingPipeline
        from ugw_slam.simulation.simulator import PulseEchoSimulator

        self.config = config
        ex = config.explorer
        self.plate = true_plate(config)
        start = start_position(config)
        if not self.plate.contains(start[None, :], margin=0.0)[0]:
            raise ConfigError(f"explorer.start_x/start_y: ({ex.start_x}, {ex.start_y}) m is "
                              "not on the plate")
        self.spec = exploration_grid(config, self.plate, start)
        seeds = np.random.SeedSequence(config.seed).spawn(5)
        self.sim_rng, self.robot_rng, self.pose_rng, self.plan_rng, self.odo_rng = (
            np.random.default_rng(s) for s in seeds)
        self.simulator = PulseEchoSimulator.from_config(config, self.plate)
        self.pipeline = SensingPipeline.from_config(config)
        self.mapper = PlateMapper(config, self.spec, grid=ex.grid)
        x, y = self.spec.centers()
        # coverage as in ugw_slam.evaluation.coverage, with the true-plate cell mask computed once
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
        # distance from each set-aside cell to the sensor's safe component when it was set aside
        self.aside_gap = np.full(self.spec.shape, np.inf)
        self.observer = observer
        self.state = LoopState(self.spec, self.plate, self.mapper, set_aside=self.blacklist)
        self.travelled = 0.0
        self.min_edge = float(self.plate.signed_distance(self.robot.sensor_xy[None, :])[0])
        self.sensor_est = self.robot.sensor_xy
        self.trace: dict[str, list] = {"distance_m": [], "coverage": [], "error_coverage": [],
                                       "sensor_xy": [], "echo_m": []}
        self.replans = 0
        self.rejected = 0
        # the start measurements, held back from the maps until all were taken (`run`)
        self._held: list[tuple[FloatArray, EchoObservation, int]] | None = None
        # SLAM mode: the echo gate's decisions in the order taken, (index into
        # mapper.observations, echo as heard, disputed as too short) for every first echo it
        # folded into the clearance bound and (index, None, False) where a veto by a minority
        # took that echo's vote (clearance.MINORITY_VETOES); a rebuild replays them at the
        # revised positions (`_rebuild_maps`)
        self._gate_log: list[tuple[int, float | None, bool]] = []
        self.margin = safety_margin(config)
        self._safe: NDArray[np.bool_] | None = None
        self._reach: tuple[NDArray[np.bool_], FloatArray, ReachMap] | None = None
        self.unreachable = 0
        self.acquisition_faults: list[str] = []
        self.safeguard = Safeguard.from_config(ex, self.sensor_est)
        self.slam = config.backend.kind != "ground-truth"
        if self.slam:
            self._init_slam()

    def _init_slam(self) -> None:
        """Backend at the known start pose (with the robot's own sensor offset), odometry."""
        ox, oy = self.robot.sensor_offset
        b = self.config.backend
        biased = b.kind == "factor-graph" and b.odometry_bias  # models the drift itself
        inflation = 1.0 if biased else ODOMETRY_INFLATION
        self._slam_config = self.config.replace(**{
            "robot.sensor_offset_x": float(ox), "robot.sensor_offset_y": float(oy),
            "backend.odometry_rotation_noise_deg_per_m":
                inflation * b.odometry_rotation_noise_deg_per_m})
        cfg = self._slam_config
        self._start_pose = np.array(self.robot.pose, dtype=float)
        self.backend = make_backend(cfg, self._start_pose, cfg.backend.kind)
        self.odometry = WheelOdometry(self.config.backend, self.odo_rng)
        self.stability = PlateStability.from_config(cfg.backend)
        self.reseed_stability = PlateStability.from_config(cfg.backend)
        self._odometry_from = self._start_pose.copy()
        self._fed: list[tuple[FloatArray, list[float] | None]] = []  # what the backend heard
        self._seeded_at: int | None = None       # measurement index of the landmark seeding
        self._map_poses: list[FloatArray] = []   # pose estimate each measurement was mapped at
        self._pose_index: list[int] = []         # backend pose of each mapper observation
        self._gated: list[EchoObservation] = []  # each mapper observation as the gate passed it
        self._unmap = False                      # the gate retracted an echo the maps still hold
        self._true_poses: list[FloatArray] = []
        self._frame: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.rebuilds = 0
        self.reseeds = 0

    # -- one measurement ------------------------------------------------------------
    def measure(self) -> str:
        """One measurement at the current pose; "" on success, else the stop reason (sensor
        off the true plate, or in SLAM mode the estimate off the grid)."""
        true_xy = self.robot.sensor_xy
        if not self.plate.contains(true_xy[None, :])[0]:
            return STOP_OFF_PLATE
        signal = self._acquire_with_retries(true_xy)
        if signal is None:
            return STOP_ACQUISITION
        raw = self.safeguard.observe(self.pipeline, signal)  # None: a refused record (lost)
        echo = None if raw is None else raw.first_echo
        mapped = raw is not None
        if self.slam:
            pose_est = self._estimate_pose(heard_echoes(raw, self.config.backend.further_echoes))
            if not self.spec.contains(self.sensor_est[None, :])[0]:
                return STOP_OFF_GRID
        else:
            tracked = self.safeguard.check_pose(self.tracked_sensor(), self.travelled)
            mapped = mapped and tracked is not None  # a LOST pose or a jump is not mapped
            self.sensor_est = self.sensor_est if tracked is None else tracked
        pose_k = len(self._fed) - 1 if self.slam else -1
        if mapped and self._held is not None:
            self._held.append((self.sensor_est.copy(), raw, pose_k))
        elif mapped:
            verdict = self.verdict(self.sensor_est, raw, self.mapper.count)
            self._map(self.sensor_est, raw, verdict, pose_k)
        stop = self.safeguard.stop_reason()
        if stop:
            return stop
        if self.slam:
            self._follow_estimate(pose_est)
        labelled = self.mapper.in_plate
        n_in = int(np.count_nonzero(labelled & self.inside_true))
        cov = n_in * self.cell_share
        err = (int(np.count_nonzero(labelled)) - n_in) * self.cell_share
        t = self.trace
        t["distance_m"].append(self.travelled)
        t["coverage"].append(float(cov))
        t["error_coverage"].append(float(err))
        t["sensor_xy"].append([float(true_xy[0]), float(true_xy[1])])
        t["echo_m"].append(None if echo is None else float(echo))
        st = self.state
        st.step, st.distance, st.coverage = len(t["distance_m"]), self.travelled, float(cov)
        st.trajectory = t["sensor_xy"]
        if self.observer is not None:
            self.observer(st)
        return ""

    def acquire(self, true_xy: FloatArray) -> FloatArray:
        """One received record z(t) with the sensor at `true_xy` (the simulator here; the
        live loop's acquisition adapter there). May raise HardwareError (a DAQ fault)."""
        return self.simulator.measure(true_xy, self.sim_rng)

    def heading_estimate(self) -> float:
        """The robot heading the planner may use: the backend's in SLAM mode, else the
        tracker's (an AR tag gives the yaw with the position)."""
        if self.slam:
            return float(self.backend.current_pose()[2])
        return float(self.robot.pose[2])

    def tracked_sensor(self) -> FloatArray:
        """The sensor position the external tracker reports (ground-truth mode)."""
        return self.pose_source.sensor_xy(self.pose_rng)

    def _acquire_with_retries(self, true_xy: FloatArray) -> FloatArray | None:
        """`acquire`, retried up to ACQUISITION_RETRIES times on HardwareError (a DAQ
        timeout or fault); None when every attempt failed (the run then stops safely)."""
        for attempt in range(ACQUISITION_RETRIES + 1):
            try:
                return self.acquire(true_xy)
            except HardwareError as exc:
                self.acquisition_faults.append(f"attempt {attempt + 1}: {exc}")
        return None

    # -- SLAM mode --------------------------------------------------------------------
    def _estimate_pose(self, echoes: list[float] | None) -> FloatArray:
        """Odometry increment since the last measurement and the echoes to the backend
        (every detected one: its own association, gate and robust kernel judge it; fed only
        the echoes the loop's gate passed, it lost the farther edge's echoes heard while the
        nearest one was in the blind range, drifted 7 cm and stopped inconsistent, seed 12);
        sets the believed sensor position and the true→estimate frame map; returns the pose."""
        pose_true = np.array(self.robot.pose, dtype=float)
        u = self.odometry.increment(self._odometry_from, pose_true, self.odo_rng)
        self._odometry_from = pose_true
        self.backend.add(u, echoes)
        self._fed.append((u, echoes))
        self._true_poses.append(pose_true)
        return self._set_belief(self.backend.current_pose())

    def _set_belief(self, pose_est: FloatArray) -> FloatArray:
        """Believed sensor position and the map from the true to the believed frame."""
        pose_true = self._odometry_from
        self.sensor_est = sensor_position(pose_est, self.robot.sensor_offset)
        self._frame = (rotation(float(pose_est[2] - pose_true[2])), pose_true[:2].copy(),
                       pose_est[:2].copy())
        return pose_est

    def _follow_estimate(self, pose_est: FloatArray) -> None:
        """Seed the landmark once the rectangle is stable (and re-seed it, see `_reseed`);
        rebuild the maps at the backend's poses when the smoothed trajectory has moved."""
        self._map_poses.append(pose_est)
        if self.backend.name != "dead-reckoning":
            est = self.mapper.estimate()
            plate = None if est is None else est.plate
            if self.backend.plate() is None:
                if self.stability.update(plate) and plate is not None:
                    self.backend.initialize_plate(plate)
                    self._seeded_at = len(self._fed) - 1
            elif self._needs_reseed(plate):
                self._reseed(plate)
        poses = self.backend.poses()
        offset = self.robot.sensor_offset
        mapped = sensor_position(np.array(self._map_poses), offset)
        current = sensor_position(poses, offset)
        zeros = np.zeros((len(poses), 1))
        if not self._unmap and not trajectory_moved(
                np.hstack([mapped, zeros]), np.hstack([current, zeros]),
                self.config.backend.rebuild_tolerance):
            return
        if self._rebuild_maps(poses):
            self._set_belief(poses[-1])
            self.rebuilds += 1

    def _rebuild_maps(self, poses: FloatArray) -> bool:
        """Clearance bound and mapper rebuilt from the stored measurements at the sensor
        positions of `poses`. The clearance bound replays the echo gate's decisions as they
        were taken (`_gate_log`: dropped echoes stay out, disputed ones stay disputed), not
        the gate again at the new positions; the mapper gets every echo the replay neither
        retracted nor took the vote of (a too-long echo the gate let pass and a later one
        took back must leave the grid too: its free disk beyond the edge moved the
        rectangle's edge out past it, 86 cm corner error with 10 % outlier echoes). False
        (maps kept) when a position is off the grid: better the old maps than measurements
        dropped."""
        if not self._pose_index:
            return False
        at = sensor_position(poses[np.array(self._pose_index)], self.robot.sensor_offset)
        if not np.all(self.spec.contains(at)):
            return False
        self._map_poses = list(poses)
        self.clearance = ClearanceGrid(self.spec, tolerance=self.config.explorer.echo_tolerance)
        for k, echo, short in self._gate_log:
            if echo is None:
                self.clearance.unvote(k)
            else:
                self.clearance.update(at[k], echo, short=short, tag=k)
        out = {*self.clearance.retracted_tags, *self.clearance.unvoted_tags}
        observations = [dataclasses.replace(obs, first_echo=None)
                        if k in out and obs.first_echo is not None else obs
                        for k, obs in enumerate(self._gated)]
        self.mapper.rebuild(at, observations)
        self._safe, self._unmap = None, False
        return True

    def _map_at_final_poses(self) -> None:
        """End of a SLAM run: the maps rebuilt at the final smoothed poses, so that the
        reported rectangle belongs to the final trajectory (during the run they follow it
        only when a sensor position moved by more than backend.rebuild_tolerance)."""
        self._rebuild_maps(self.backend.poses())

    def _needs_reseed(self, plate: Plate | None) -> bool:
        """The landmark was seeded from a wrong rectangle (typically a ghost edge from a
        second-order echo, stable while the robot moves parallel to it): the mapper's
        rectangle, built at the backend's own poses, has moved away from the landmark by
        more than backend.echo_gate and is stable there."""
        landmark = self.backend.plate()
        if plate is None or landmark is None:
            self.reseed_stability.update(None)
            return False
        if max_corner_error(plate, landmark) <= self.config.backend.echo_gate:
            self.reseed_stability.update(None)
            return False
        return self.reseed_stability.update(plate)

    def _reseed(self, plate: Plate) -> None:
        """A fresh backend fed the same measurements, seeded with `plate` where the landmark
        was first seeded, as if that rectangle had been known then."""
        cfg = self._slam_config
        backend = make_backend(cfg, self._start_pose, cfg.backend.kind)
        for k, (u, echo) in enumerate(self._fed):
            backend.add(u, echo)
            if k == self._seeded_at:
                backend.initialize_plate(plate)
        self.backend = backend
        self.reseed_stability.update(None)
        self.reseeds += 1

    def to_true(self, point: FloatArray) -> FloatArray:
        """A point of the estimate (world) frame where the robot, which moves relative to
        its belief, will take it: the identity with ground-truth poses."""
        if not self.slam or self._frame is None:
            return point
        rot, true_xy, est_xy = self._frame
        return rot.T @ (point - est_xy) + true_xy

    def verdict(self, xy: FloatArray, obs: EchoObservation, index: int) -> Verdict:
        """The echo gate on one first echo (`ClearanceGrid.offer`: the edge distance is
        1-Lipschitz, e(s) ≤ d*_k + |s − s_k|), for the measurement that will be the mapper's
        `index`-th; in SLAM mode its decision is logged for the rebuilds."""
        echo = obs.first_echo
        unvoted = len(self.clearance.unvoted_tags)
        verdict = self.clearance.offer(xy, echo, self.config.explorer.echo_gate, tag=index)
        if not self.slam:
            return verdict
        if echo is not None and not verdict.dropped:
            self._gate_log.append((index, float(echo), verdict.mapped is None))
        for k in self.clearance.unvoted_tags[unvoted:]:
            self._gate_log.append((k, None, False))
            self._unmap = True
        return verdict

    def _map(self, xy: FloatArray, obs: EchoObservation, verdict: Verdict,
             pose_index: int) -> None:
        """Map one measurement (taken at backend pose `pose_index` in SLAM mode) as the gate
        judged it: the mapper sees "no echo" for a first echo dropped or disputed; dropped
        echoes and retracted disks count as rejected."""
        if verdict.mapped != obs.first_echo:
            obs = dataclasses.replace(obs, first_echo=verdict.mapped)
        self.mapper.update(xy, obs)
        if self.slam:
            self._pose_index.append(pose_index)
            self._gated.append(obs)
            self._unmap = self._unmap or verdict.retracted > 0
        self.rejected += verdict.dropped + verdict.retracted
        self.safeguard.note_echo(verdict.dropped or verdict.retracted > 0)
        self._safe = None

    def _map_start(self, held: list[tuple[FloatArray, EchoObservation, int]]) -> None:
        """Map the start measurements, held back until all were taken: the gate hears them
        in `start_order` (a too-short or too-long first echo would otherwise be the only
        voter on the next ones), the mapper gets them in the order taken."""
        order = start_order([obs.first_echo for _, obs, _ in held])
        first = self.mapper.count
        verdicts = {k: self.verdict(held[k][0], held[k][1], first + k) for k in order}
        for k, (xy, obs, pose_k) in enumerate(held):
            self._map(xy, obs, verdicts[k], pose_k)

    def safe(self) -> NDArray[np.bool_]:
        """Cells the sensor may cross now (cached until the next measurement)."""
        if self._safe is None:
            in_plate = self.mapper.in_plate
            self._safe = safe_cells(in_plate, self.clearance.mask(self.margin, within=in_plate))
            self._rejoin(self._safe)
        return self._safe

    def _rejoin(self, safe: NDArray[np.bool_], reach: int = 3) -> None:
        """A sensor believed a few mm outside the safe cells (SLAM mode: the estimate moved
        after the plan) may go straight back to the nearest safe cell within `reach` cells:
        that line of cells counts as safe. Without it every path would start in an unsafe
        cell and the run would stop at once (5 of 20 factor-graph runs did)."""
        if not self.spec.contains(self.sensor_est[None, :])[0]:
            return
        i, j = (int(k[0]) for k in self.spec.index(self.sensor_est))
        if safe[i, j]:
            return
        r0, c0 = max(i - reach, 0), max(j - reach, 0)
        rows, cols = np.nonzero(safe[r0:i + reach + 1, c0:j + reach + 1])
        if rows.size == 0:
            return
        k = int(np.argmin((rows + r0 - i) ** 2 + (cols + c0 - j) ** 2))
        ti, tj = rows[k] + r0, cols[k] + c0
        n = max(abs(ti - i), abs(tj - j)) + 1
        line = np.rint(np.linspace((i, j), (ti, tj), n)).astype(int)
        safe[line[:, 0], line[:, 1]] = True

    def reach(self) -> ReachMap:
        """The sensor's safe component and nearest cells over the in-plate box (cached for
        the current safe cells and sensor position)."""
        safe = self.safe()
        cached = self._reach
        if cached is None or cached[0] is not safe or not np.array_equal(cached[1],
                                                                         self.sensor_est):
            cached = (safe, self.sensor_est.copy(),
                      ReachMap(safe, self.spec, self.sensor_est, self.mapper.in_plate))
            self._reach = cached
        return cached[2]

    def gap(self, points: FloatArray) -> FloatArray:
        """`reach_gap` of the points from the sensor now: the cached `reach` map, or one
        built for them when they lie outside its in-plate box (a goal after a rebuild)."""
        reach = self.reach()
        if reach.covers(points):
            return reach.gap(points)
        return reach_gap(self.safe(), self.spec, self.sensor_est, points)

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
            pts = fr.xy[idx]
            ok = np.hypot(*(pts - self.sensor_est).T) - self.gap(pts) >= ex.measure_step
            candidates[idx[~ok]] = False  # approachable: a safe motion brings it Δ closer
        self.unreachable = int(np.count_nonzero(fr.valid & ~candidates))
        plan = self._choose(fr, candidates, safe)
        if plan is None and self._readmit(fr, safe):
            return self.replan()
        return STOP_NO_VALID if plan is None else plan

    def _choose(self, fr: Frontiers, candidates: NDArray[np.bool_],
                safe: NDArray[np.bool_]) -> tuple[FloatArray, Path] | None:
        """The strategy's goal among the candidates and a safe path to it; a goal the path
        planner cannot serve is set aside and the strategy asked again."""
        heading, echoes = self.heading_estimate(), self.clearance.echoes()
        while candidates.any():
            idx = np.flatnonzero(candidates)
            ctx = PlanningContext(fr.xy[idx], self.sensor_est, self.mapper.probability,
                                  self.spec, self.state.plate_estimate, self.plate,
                                  heading, echoes)
            k = idx[self.strategy.choose(ctx, self.plan_rng)]
            path = plan_path(safe, self.spec, self.sensor_est, fr.xy[k],
                             tail=self.margin + 3 * self.spec.cell)
            if path is not None and path.length > 1e-3:
                return fr.xy[k], path
            self._mark(fr.rows[k:k + 1], fr.cols[k:k + 1], fr.xy[k:k + 1])
            candidates[k] = False
            self.unreachable += 1
        return None

    def _mark(self, rows: NDArray[np.intp], cols: NDArray[np.intp], xy: FloatArray) -> None:
        """Set frontier cells aside, remembering how far the safe component was from them."""
        self.blacklist[rows, cols] = True
        self.aside_gap[rows, cols] = self.gap(xy)

    def _readmit(self, fr: Frontiers, safe: NDArray[np.bool_]) -> bool:
        """Before the run stops: a set-aside mark lapses when the safe component has come at
        least Δ closer to its point since (new echoes widened it, e.g. while the robot crept
        out of a start near two edges); True when any did. Each lapse needs the gap to shrink
        by Δ, so this cannot cycle without new knowledge."""
        marked = np.flatnonzero(fr.valid & self.blacklist[fr.rows, fr.cols])
        if marked.size == 0:
            return False
        rows, cols = fr.rows[marked], fr.cols[marked]
        gap = self.gap(fr.xy[marked])
        lapsed = gap < self.aside_gap[rows, cols] - self.config.explorer.measure_step
        self.blacklist[rows[lapsed], cols[lapsed]] = False
        return bool(lapsed.any())

    def set_aside(self) -> None:
        """Standing at the safety margin, the sensor is as close as it may come to the nearby
        valid frontier points that no safe motion brings 3Δ closer (within 4ρ): those that a
        measurement from the margin has covered (radius grid below ρ_eff, the smallest first
        echo the margin lets the sensor reach, or ρ if larger) are set aside until the safe
        component comes Δ closer (`_readmit`). While the safe region is smaller than a disk
        of radius ρ (the start), only Δ of progress is asked for: there the region is small
        because little is known, not because of an edge, and asking for 3Δ set every point
        aside at a start 0.2 m from two edges (5 of 30 runs stopped at 7.5 % coverage)."""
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
        small = np.count_nonzero(self.safe()) * self.spec.cell**2 < np.pi * ex.rho**2
        ok = approachable(self.safe(), self.spec, self.sensor_est, fr.xy[idx],
                          (1 if small else 3) * ex.measure_step, window=4 * ex.rho)
        if not ok.all():
            bad = idx[~ok]
            self._mark(fr.rows[bad], fr.cols[bad], fr.xy[bad])

    # -- motion ---------------------------------------------------------------------
    def advance(self, waypoints: list[FloatArray], step: float) -> float:
        """Drive the sensor up to `step` along the waypoints; returns the travelled length."""
        moved = 0.0
        while waypoints and step - moved > 1e-6:
            travelled, reached = self.drive_towards(self.to_true(waypoints[0]), step - moved)
            moved += travelled
            if reached:
                waypoints.pop(0)
            elif travelled < 1e-9:
                break
        return moved

    def drive_towards(self, target: FloatArray, max_travel: float) -> tuple[float, bool]:
        """Move the sensor towards `target` by at most `max_travel` of sensor path (the
        simulated robot here; the live loop's robot adapter there); returns the travelled
        length and whether the sensor has reached `target`."""
        m = self.robot.drive(target, max_travel, self.robot_rng)
        self.min_edge = min(self.min_edge, float(self.plate.signed_distance(m.sensor_path).min()))
        return m.travelled, bool(np.hypot(*(self.robot.sensor_xy - target)) < 1e-3)

    def run(self, progress: bool) -> ExplorationResult:
        from tqdm import tqdm

        ex = self.config.explorer
        bar = tqdm(total=ex.max_distance, unit="m", disable=not progress, leave=False,
                   bar_format="{desc} {n:.2f}/{total:.0f} m [{elapsed}] {postfix}")
        self._held = []
        stopped = self.measure()
        for _ in range(ex.bootstrap_measurements - 1):
            if stopped:
                break
            stopped = self.measure()
        held, self._held = self._held, None
        self._map_start(held)
        if not stopped:
            stopped = self.safeguard.stop_reason()
        for _ in range(ex.bootstrap_measurements):  # no echo yet: listen again in place
            if stopped or self.mapper.in_plate.any():
                break
            stopped = self.measure()
        need_plan, goal, waypoints, since_plan = True, None, [], 0.0
        timed, before = False, None   # replanning only for s_exp; the goal before this one
        rechecks, planned = 0, 0      # measurements in place; rejected echoes at the last plan
        while not stopped:
            if self.travelled >= ex.max_distance - 1e-9:
                stopped = STOP_MAX_DISTANCE
                break
            if need_plan:
                plan = self.replan()
                if plan == STOP_NO_VALID and rechecks < RECHECKS and self.rejected > planned:
                    rechecks += 1     # see RECHECKS
                    stopped = self.measure()
                    continue
                if isinstance(plan, str):
                    stopped = plan
                    break
                rechecks, planned = 0, self.rejected
                since_plan, need_plan = 0.0, False
                if timed and self._flips_back(plan[0], before):
                    timed = False  # keep going to the current goal (see _flips_back)
                else:
                    before, (goal, path) = goal, plan
                    waypoints = list(path.waypoints[1:])
                    self.state.goal, self.state.waypoints = goal, waypoints
            moved = self.advance(waypoints, min(ex.measure_step, ex.max_distance - self.travelled))
            if moved < 1e-6:
                i, j = self.spec.index(goal)
                self._mark(i, j, goal[None, :])
                need_plan = True
                continue
            self.travelled += moved
            since_plan += moved
            stopped = self.measure()
            if stopped:
                break
            bar.update(moved)
            bar.set_postfix_str(f"coverage {self.state.coverage:.1%}, "
                                f"{self.state.step} measurements", refresh=False)
            valid = point_is_valid(self.mapper.in_plate, self.mapper.radius, self.spec, ex.rho,
                                   goal)
            self.set_aside()
            if not waypoints and (np.hypot(*(goal - self.sensor_est))
                                  - self.gap(goal[None, :])[0] < ex.measure_step):
                i, j = self.spec.index(goal)  # at the end of a path that stops short of it
                self._mark(i, j, goal[None, :])
            clear = path_clear(self.safe(), self.spec, [self.sensor_est, *waypoints])
            must = not waypoints or not valid or not clear
            timed = (not must and self.strategy.multi_step
                     and since_plan >= replan_distance(self.strategy, ex.s_exp) - 1e-9)
            need_plan = must or timed
        bar.close()
        return self.result(stopped)

    def _flips_back(self, new_goal: FloatArray, before: FloatArray | None) -> bool:
        """A timed replan (s_exp) that picks the goal abandoned at the previous replan while
        the current goal is still valid and reachable: the utility is flip-flopping between
        two goals (seen with the prior strategy: 30 m between two edge points), so the loop
        keeps the current goal until it is reached or becomes invalid."""
        return before is not None and float(np.hypot(*(new_goal - before))) < 2 * self.spec.cell

    def result(self, stopped: str) -> ExplorationResult:
        """The run so far as an `ExplorationResult` that stopped because of `stopped`."""
        ex = self.config.explorer
        if self.slam:
            self._map_at_final_poses()
        estimate = self.mapper.estimate()
        t = self.trace
        result = ExplorationResult(
            strategy=self.strategy.name, grid=ex.grid, backend=self.config.backend.kind,
            seed=self.config.seed, plate_true=self.plate,
            plate_estimate=estimate.plate if estimate is not None else None,
            distance_m=t["distance_m"], coverage=t["coverage"],
            error_coverage=t["error_coverage"], sensor_xy=t["sensor_xy"], echo_m=t["echo_m"],
            min_edge_distance_m=self.min_edge, stopped_because=stopped,
            steps=len(t["distance_m"]), robot=self.config.robot.kind, replans=self.replans,
            echoes_rejected=self.rejected, unreachable_frontiers=self.unreachable)
        if self.slam:
            self._slam_result(result)
        return result

    def _slam_result(self, result: ExplorationResult) -> None:
        """Trajectories and SLAM errors (world frame and SE(2)-aligned) of a SLAM run."""
        poses = self.backend.poses()
        true = np.array(self._true_poses).reshape(-1, 3)
        result.trajectory_estimate = poses.tolist()
        result.trajectory_true = true.tolist()
        result.rebuilds, result.reseeds = self.rebuilds, self.reseeds
        if len(poses) >= 2:
            result.slam = slam_errors(poses, true, result.plate_estimate, self.plate)


def run_exploration(config: Config, *, progress: bool = False,
                    observer: Callable[[LoopState], None] | None = None,
                    strategy: Strategy | None = None) -> ExplorationResult:
    """One autonomous exploration of the simulated plate (Algorithm 2 inside sec. 3.1.5).

    `observer` is called after every measurement with the loop's `LoopState` (for figures);
    `strategy` overrides the registered explorer.strategy (to try a new one).
    """
    return ExplorationRun(config, observer, strategy).run(progress)
