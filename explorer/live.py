"""The live loop: the exploration loop of explorer/engine/loop.py on the hardware adapters.

`LiveRun` is an `ExplorationRun` whose seams go to the adapters of ugw_slam.io.adapters; every
decision (mapper, clearance bound, echo gate, replanning, set-aside points, strategy, safe
paths, stopping) is the simulated loop's own (thesis sec. 3.1.5-3.1.7, Algorithm 2):

- `acquire` fires the acquisition adapter. The record is cast to float32 first, which is what
  the dataset stores, so the live estimate is computed from exactly the recorded data.
- `measure` reads the pose adapter before each acquisition (the robot stands still between
  goals), waiting out LOST readings for up to `LiveOptions.pose_timeout` seconds.
  `tracked_sensor` turns the reading into the sensor position pose ∘ sensor_offset and
  appends the measurement (signal as recorded, tracked pose or a NaN row when LOST, no
  odometry, time since the first acquisition) to the format-v1 dataset, which flushes it. A
  LOST pose is not mapped, and too many in a row stop the run (the loop's safeguard,
  "tracker_lost"), as do acquisitions that still fail after the retries ("acquisition_fault").
- `drive_towards` drives the goal-based robot adapter: the next goal is at most Δ =
  explorer.measure_step further along the planned segment; `go_to(goal)`, then `status()` is
  polled until ARRIVED, so one measurement is taken per Δ as in the simulated loop. An ERROR
  status stops the run with "robot_fault", STOPPED/IDLE (e.g. an operator's stop) with
  "robot_stopped", no arrival within `goal_timeout` with "robot_timeout".
- KeyboardInterrupt (Ctrl-C; the command line maps SIGTERM to it) stops the run with
  "interrupted". Whatever ends the run, the robot is stopped and the dataset closed.

By default every adapter is a simulated twin (ugw_slam/io/adapters/simulated.py) on the loop's
own simulated world (config.plate, the start of config.explorer): a unicycle robot with the
loop robot's sensor offset (0 for the particle), a tracker with the noise and dropouts of
config.simulation.tracker_*, and the loop's pulse-echo simulator at the robot's true sensor
position, all on one `SimulatedClock`; the world frame is the tracker's ("plate") frame.
`lab_adapters` builds the real ones from a lab TOML (manual robot, ArUco or bag tracker,
NI DAQ). There is no true plate in the lab: the loop's reference plate is then a square
filling the grid around the tracked start (so the off-plate check is an off-grid check),
coverage against ground truth is not reported, and the estimated in-plate area (cells
labelled in-plate) is. `record` drives a given list of goals instead of exploring.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from explorer.engine.loop import ExplorationResult, ExplorationRun, LoopState
from explorer.planning.strategies import Strategy
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, DatasetError, HardwareError
from ugw_slam.core.geometry import Plate, plate_to_world, sensor_position
from ugw_slam.io.adapters.base import (
    Acquired,
    Acquisition,
    PoseReading,
    PoseSource,
    Robot,
    RobotState,
)
from ugw_slam.io.adapters.lab import LabSettings
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter, read_dataset
from ugw_slam.io.measurement import measurement_from

FloatArray = NDArray[np.float64]

STOP_INTERRUPTED = "interrupted"
STOP_ROBOT_FAULT = "robot_fault"
STOP_ROBOT_STOPPED = "robot_stopped"
STOP_ROBOT_TIMEOUT = "robot_timeout"
STOP_PATH_DONE = "path_done"
#: arrival tolerance of the simulated robot twin [m]: its last step lands on the goal, so a
#: tight tolerance makes it go exactly where the plan says, like the simulated loop's robots
TWIN_TOLERANCE = 1e-6
#: stop reasons that are faults of the hardware (the command line exits with code 1)
FAULT_STOPS = ("acquisition_fault", "signal_lost", "tracker_lost", "inconsistent_estimate",
               "sensor_off_plate", STOP_ROBOT_FAULT, STOP_ROBOT_STOPPED, STOP_ROBOT_TIMEOUT)


def _nothing() -> None:
    return None


@dataclass
class LiveAdapters:
    """The three adapters of a run, the clock they share and how to wait on it (seconds);
    `close` releases them (DAQ tasks, camera)."""

    acquisition: Acquisition
    pose_source: PoseSource
    robot: Robot
    sensor_offset: tuple[float, float]
    now: Callable[[], float] = time.monotonic
    wait: Callable[[float], None] = time.sleep
    poll_period: float = 0.2
    goal_timeout: float | None = None
    close: Callable[[], None] = _nothing
    names: str = "lab"


@dataclass(frozen=True)
class LiveOptions:
    """Tolerances of the live loop: LOST tracker readings are waited out for `pose_timeout`
    seconds, polling every `pose_poll` seconds."""

    pose_timeout: float = 1.0
    pose_poll: float = 0.1

    def __post_init__(self) -> None:
        if not (self.pose_timeout >= 0 and self.pose_poll > 0):
            raise ConfigError(f"live options: pose_timeout must be >= 0 and pose_poll > 0, "
                              f"got {self.pose_timeout!r}, {self.pose_poll!r}")


class _Stop(Exception):
    """Ends the run from inside a seam with a stop reason (caught by `LiveRun`)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(reason)
        self.reason, self.detail = reason, detail


@dataclass
class TrackedBody:
    """What the loop reads of a real robot: its last tracked pose and the sensor offset."""

    pose: FloatArray
    sensor_offset: FloatArray

    @property
    def sensor_xy(self) -> FloatArray:
        return sensor_position(self.pose, self.sensor_offset)


@dataclass
class LiveResult:
    """A live (or recording) run: the exploration result plus what was recorded."""

    exploration: ExplorationResult
    dataset: Path
    measurements: int
    plate_known: bool
    in_plate_area_m2: float
    acquisition_faults: list[str]
    adapters: str
    mode: str
    stop_detail: str = ""
    area_trace: list[float] = field(default_factory=list)
    plate_estimate_loop: Plate | None = None   # the loop's own M̂ on the live grid

    @property
    def stopped_because(self) -> str:
        return self.exploration.stopped_because

    def to_json(self) -> dict[str, Any]:
        """`ExplorationResult.to_json` (DESIGN.md) plus the recording; without ground truth
        (lab) plate_true, coverage and min_edge_distance_m are null."""
        out = self.exploration.to_json()
        if not self.plate_known:
            out["plate_true"] = {"corners": None}
            out["coverage"] = out["min_edge_distance_m"] = None
            out["trace"]["coverage"] = out["trace"]["error_coverage"] = None
        out["trace"]["in_plate_area_m2"] = self.area_trace
        out.update({"mode": self.mode, "adapters": self.adapters, "dataset": str(self.dataset),
                    "measurements_recorded": self.measurements,
                    "in_plate_area_m2": self.in_plate_area_m2,
                    "acquisition_faults": self.acquisition_faults,
                    "stop_detail": self.stop_detail,
                    "plate_estimate_loop": {"corners": None if self.plate_estimate_loop is None
                                            else self.plate_estimate_loop.corners.tolist()}})
        return out


def _lab_config(config: Config, start_xy: FloatArray) -> Config:
    """`config` whose reference plate is the square filling the grid around the tracked start
    (there is no true plate in the lab; see the module docstring)."""
    half = config.explorer.grid_half_extent or config.mapping.grid_margin
    side = 2 * (half - 3 * config.mapping.cell_size)
    return config.replace(**{
        "plate.width": side, "plate.height": side, "plate.angle_deg": 0.0,
        "plate.x0": float(start_xy[0]) - side / 2, "plate.y0": float(start_xy[1]) - side / 2,
        "explorer.start_x": side / 2, "explorer.start_y": side / 2})


class LiveRun(ExplorationRun):
    """Exploration (or recording) on the adapters; see the module docstring.

    `adapters` None: the simulated twins on config's world. `dataset` is the format-v1 file
    written as the run goes (refused if it exists, unless `overwrite`).
    """

    def __init__(self, config: Config, dataset: str | Path, *,
                 adapters: LiveAdapters | None = None,
                 observer: Callable[[LoopState], None] | None = None,
                 strategy: Strategy | None = None, options: LiveOptions | None = None,
                 overwrite: bool = False) -> None:
        if config.backend.kind != "ground-truth":
            raise ConfigError(f"backend.kind: the live loop uses the tracker poses "
                              f"(ground-truth); {config.backend.kind!r} needs wheel odometry, "
                              "which no adapter provides")
        self.options = options or LiveOptions()
        self.plate_known = adapters is None
        self._reading: PoseReading | None = None
        self._bar: Any = None
        if adapters is not None:
            if config.explorer.strategy == "prior" and strategy is None:
                raise ConfigError("explorer.strategy: 'prior' needs the true plate, which a "
                                  "lab run does not have")
            self.adapters = adapters
            self._reading = self._read_pose()
            if not self._reading.valid:
                raise HardwareError("tracker: no robot pose at the start (waited "
                                    f"{self.options.pose_timeout:g} s); bring the tags into "
                                    "view")
            start = sensor_position(self._reading.pose, adapters.sensor_offset)
            config = _lab_config(config, start)
        super().__init__(config, observer, strategy)
        if adapters is None:
            adapters = self._simulated_adapters()
            self.adapters = adapters
        else:
            self.robot = TrackedBody(np.array(self._reading.pose, dtype=float),
                                     np.asarray(adapters.sensor_offset, dtype=float))
            self.sensor_est = self.robot.sensor_xy
        self.vehicle = adapters.robot
        self.sensor_offset = np.asarray(adapters.sensor_offset, dtype=float)
        self._commanded = self.robot.sensor_xy
        self._t0: float | None = None
        self._acquired: Acquired | None = None
        self.area_trace: list[float] = []
        self._path_xy: list[FloatArray] = []       # tracked sensor of each recorded pose
        self._path_echo: list[float | None] = []   # its first echo before the gate
        self.writer = self._open_dataset(Path(dataset), overwrite)

    # -- construction -----------------------------------------------------------------
    def _simulated_adapters(self) -> LiveAdapters:
        """The twins on the loop's world, on the RNG streams of the simulated loop."""
        from ugw_slam.io.adapters.simulated import (
            SimulatedAcquisition,
            SimulatedClock,
            SimulatedPoseSource,
            SimulatedRobot,
            SimulatedRobotSettings,
        )

        cfg = self.config
        clock = SimulatedClock()
        offset = (float(self.robot.sensor_offset[0]), float(self.robot.sensor_offset[1]))
        twin = SimulatedRobot(self.robot.pose, clock, sensor_offset=offset,
                              settings=SimulatedRobotSettings(
                                  max_speed=cfg.robot.max_speed,
                                  max_turn_rate=float(np.deg2rad(cfg.robot.max_turn_rate_deg)),
                                  tolerance=TWIN_TOLERANCE))
        self.robot = twin  # the loop reads the true sensor position from the twin
        sim = cfg.simulation
        tracker = SimulatedPoseSource(lambda _t: twin.pose, clock, self.pose_rng,
                                      position_noise=sim.tracker_position_noise,
                                      yaw_noise=float(np.deg2rad(sim.tracker_yaw_noise_deg)),
                                      dropout_rate=sim.tracker_dropout_rate)
        acquisition = SimulatedAcquisition(
            lambda _t: self.simulator.measure(twin.sensor_xy, self.sim_rng),
            cfg.signal.sampling_rate, clock, record_duration=cfg.signal.record_duration)
        return LiveAdapters(acquisition, tracker, twin, offset, now=clock.now,
                            wait=clock.advance, poll_period=0.0, goal_timeout=60.0,
                            names="simulated")

    def _open_dataset(self, path: Path, overwrite: bool) -> DatasetWriter:
        from ugw_slam.physics.excitation import tone_burst
        from ugw_slam.physics.material import Material

        cfg = self.config
        sig, mat = cfg.signal, Material.from_config(cfg.material)
        where = ("simulated plate corners " + str(np.round(self.plate.corners, 4).tolist())
                 if self.plate_known else "lab run")
        meta = DatasetMeta(
            sampling_rate=sig.sampling_rate, center_frequency=sig.center_frequency,
            cycles=sig.cycles, plate_thickness=cfg.plate.thickness, material=cfg.material.name,
            sensor_offset=(float(self.sensor_offset[0]), float(self.sensor_offset[1])),
            description=f"ugw live ({self.adapters.names} adapters): {where}, seed {cfg.seed}",
            longitudinal_velocity=mat.longitudinal_velocity,
            transverse_velocity=mat.transverse_velocity)
        return DatasetWriter(path, meta, tone_burst(sig.center_frequency, sig.cycles,
                                                    sig.sampling_rate),
                             n_samples=self.pipeline.n_samples,
                             ground_truth_corners=self.plate.corners if self.plate_known
                             else None, overwrite=overwrite)

    # -- seams of ExplorationRun ----------------------------------------------------------
    def _read_pose(self) -> PoseReading:
        """The tracker's reading; LOST readings are waited out for up to
        options.pose_timeout, then the last (LOST) one is returned."""
        a, opt = self.adapters, self.options
        start = a.now()
        while True:
            reading = a.pose_source.latest()
            if reading.valid or a.now() - start >= opt.pose_timeout:
                return reading
            a.wait(opt.pose_poll)

    def measure(self) -> str:
        """Read the tracker (LOST readings waited out), then ExplorationRun.measure:
        acquire → record → map (a LOST pose is recorded as NaN and not mapped)."""
        self._reading = self._read_pose()
        if self._reading.valid and isinstance(self.robot, TrackedBody):
            self.robot.pose = np.array(self._reading.pose, dtype=float)
        stopped = super().measure()
        if not stopped:
            if self._reading.valid:
                self._path_xy.append(sensor_position(self._reading.pose, self.sensor_offset))
                self._path_echo.append(self.trace["echo_m"][-1])
            labelled = int(np.count_nonzero(self.mapper.in_plate))
            self.area_trace.append(labelled * self.spec.cell**2)
            self._progress()
        return stopped

    def acquire(self, true_xy: FloatArray) -> FloatArray:
        """One record from the acquisition adapter, as the dataset stores it (float32)."""
        got = self.adapters.acquisition.acquire()
        z = np.asarray(got.signal, dtype=np.float32)
        if abs(got.sampling_rate - self.config.signal.sampling_rate) > \
                1e-9 * self.config.signal.sampling_rate:
            raise ConfigError(f"signal.sampling_rate: the acquisition samples at "
                              f"{got.sampling_rate:g} Hz but the config says "
                              f"{self.config.signal.sampling_rate:g} Hz; set them equal")
        if z.ndim != 1 or z.size != self.pipeline.n_samples:
            raise ConfigError(f"signal.record_duration: the acquisition returned "
                              f"{z.shape} samples, the config asks for "
                              f"{self.pipeline.n_samples} "
                              f"({self.config.signal.record_duration:g} s); set them equal")
        self._acquired = Acquired(z, got.sampling_rate, got.timestamp)
        return z.astype(np.float64)

    def tracked_sensor(self) -> FloatArray:
        """Sensor position pose ∘ offset of the reading taken with this record; the record
        and the pose go to the dataset first."""
        assert self._acquired is not None and self._reading is not None
        if self._t0 is None:
            self._t0 = self._acquired.timestamp
        m = measurement_from(self._acquired, self._reading, self._t0)
        self.writer.append(m)
        if m.pose is None:
            return np.full(2, np.nan)  # LOST: ExplorationRun does not map it
        return sensor_position(m.pose, self.sensor_offset)

    def drive_towards(self, target: FloatArray, max_travel: float) -> tuple[float, bool]:
        """Next goal at most `max_travel` along the segment from the last goal to `target`;
        go_to it and poll status() until ARRIVED (module docstring for the stops)."""
        here = self._commanded
        d = float(np.hypot(*(target - here)))
        if d < 1e-9:
            return 0.0, True
        goal = target if d <= max_travel else here + (target - here) * (max_travel / d)
        # reached within 1 mm, as the simulated loop's robots count it
        reached = bool(np.hypot(*(goal - target)) < 1e-3)
        self.state.goal = np.asarray(goal, dtype=float)
        a = self.adapters
        a.robot.go_to((float(goal[0]), float(goal[1])))
        started = a.now()
        while True:
            st = a.robot.status()
            if self.plate_known:
                edge = self.plate.signed_distance(self.robot.sensor_xy[None, :])[0]
                self.min_edge = min(self.min_edge, float(edge))
            if st.state is RobotState.ARRIVED:
                break
            if st.state is RobotState.ERROR:
                raise _Stop(STOP_ROBOT_FAULT, st.message)
            if st.state is not RobotState.MOVING:
                raise _Stop(STOP_ROBOT_STOPPED, st.message or st.state.value)
            if a.goal_timeout is not None and a.now() - started > a.goal_timeout:
                raise _Stop(STOP_ROBOT_TIMEOUT, f"goal ({goal[0]:.3f}, {goal[1]:.3f}) not "
                                                f"reached within {a.goal_timeout:g} s")
            if a.poll_period:
                a.wait(a.poll_period)
        self._commanded = np.asarray(goal, dtype=float)
        return float(np.hypot(*(goal - here))), reached

    # -- running ---------------------------------------------------------------------
    def final_estimate(self) -> Plate | None:
        """M̂ of the recorded run: the mapper rebuilt from its own measurements on the grid
        covering the recorded path, sized as `ugw process` sizes it (offline.grid_for_path:
        tracked sensor positions, first echoes before the gate), so the estimate does not
        depend on where the live grid lay: the grid centre fixes the beamforming map's r
        lattice, which moves M̂ by up to ~1 mm (eq. 3.4-3.5)."""
        from ugw_slam.mapping.mapper import PlateMapper
        from ugw_slam.offline import grid_for_path

        if not self.mapper.count or not self._path_xy:
            return None
        spec = grid_for_path(np.array(self._path_xy), self._path_echo, self.config)
        mapper = PlateMapper(self.config, spec, self.config.explorer.grid)
        mapper.rebuild(np.array(self.mapper.positions), self.mapper.observations)
        est = mapper.estimate()
        return None if est is None else est.plate

    def _progress(self) -> None:
        if self._bar is None:
            return
        st = self.state
        area = (f"coverage {st.coverage:.1%}" if self.plate_known
                else f"in-plate {self.area_trace[-1]:.2f} m²")
        goal = "-" if st.goal is None else f"({st.goal[0]:.2f}, {st.goal[1]:.2f})"
        self._bar.update(self.travelled - self._bar.n)
        self._bar.set_postfix_str(f"{area}, {st.step} measurements, goal {goal}", refresh=False)

    def run(self, progress: bool = False) -> LiveResult:  # type: ignore[override]
        """Explore until a stop reason (loop.py), a fault or an interrupt."""
        return self._guarded(lambda: super(LiveRun, self).run(False).stopped_because,
                             progress, "explore")

    def record(self, goals: Sequence[FloatArray] | FloatArray,
               progress: bool = False) -> LiveResult:
        """Drive the sensor through `goals` (world = tracker frame), measuring every
        explorer.measure_step of travel, without exploration decisions."""
        pts = np.asarray(goals, dtype=float).reshape(-1, 2)
        step = self.config.explorer.measure_step

        def body() -> str:
            stopped = self.measure()
            for goal in pts:
                reached = False
                while not (stopped or reached):
                    moved, reached = self.drive_towards(goal, step)
                    if moved > 0.0:
                        self.travelled += moved
                        stopped = self.measure()
                if stopped:
                    return stopped
            return STOP_PATH_DONE

        return self._guarded(body, progress, "record")

    def _guarded(self, body: Callable[[], str], progress: bool, mode: str) -> LiveResult:
        from tqdm import tqdm

        self._bar = tqdm(total=self.config.explorer.max_distance, unit="m", disable=not progress,
                         leave=False, bar_format="{desc} {n:.2f}/{total:.0f} m [{elapsed}] "
                                                 "{postfix}")
        detail = ""
        try:
            stopped = body()
        except KeyboardInterrupt:
            self._halt()
            stopped = STOP_INTERRUPTED
        except _Stop as exc:
            self._halt()
            stopped, detail = exc.reason, exc.detail
        finally:
            try:
                self._halt()
            finally:
                self._bar.close()
                try:
                    self.writer.close()
                finally:
                    self.adapters.close()
        if stopped == "acquisition_fault" and self.acquisition_faults:
            detail = self.acquisition_faults[-1]
        result = self.result(stopped)
        loop_estimate = result.plate_estimate
        result.plate_estimate = self.final_estimate()
        labelled = int(np.count_nonzero(self.mapper.in_plate))
        return LiveResult(result, self.writer.path, self._recorded(), self.plate_known,
                          labelled * self.spec.cell**2, list(self.acquisition_faults),
                          self.adapters.names, mode, detail, self.area_trace, loop_estimate)

    def _recorded(self) -> int:
        """Measurements in the closed file (an interrupt inside `append` may leave one more
        complete row than the writer counted)."""
        try:
            return len(read_dataset(self.writer.path))
        except DatasetError:
            return len(self.writer)

    def _halt(self) -> None:
        """Stop the robot (idempotent)."""
        self.vehicle.stop()


def lawnmower_goals(config: Config, *, margin: float, spacing: float,
                    simulated: bool) -> FloatArray:
    """Sensor goals of the lawn-mower path (ugw_slam.simulation.dataset) on config.plate: in
    the world frame of the simulated plate, or in the plate (tracker) frame in the lab."""
    from ugw_slam.simulation.dataset import lawnmower_sensor_path

    p = config.plate
    local = lawnmower_sensor_path(p.width, p.height, margin=margin, spacing=spacing,
                                  step=config.explorer.measure_step)[:, :2]
    if not simulated:
        return local
    return plate_to_world(local, np.deg2rad(p.angle_deg), (p.x0, p.y0))


def plate_goals(config: Config, goals: FloatArray, *, simulated: bool) -> FloatArray:
    """Goals given in the plate frame → the loop's frame (world for the simulated plate)."""
    if not simulated:
        return goals
    p = config.plate
    return plate_to_world(goals, np.deg2rad(p.angle_deg), (p.x0, p.y0))


def lab_adapters(config: Config, lab: LabSettings) -> LiveAdapters | None:
    """Adapters named by a lab TOML (`ugw_slam.io.adapters.lab.LabSettings`); None when all three
    roles are simulated. Supported: all simulated, or robot = manual with pose = aruco | bag
    and acquisition = nidaq."""
    roles = (lab.acquisition, lab.pose, lab.robot)
    if roles == ("simulated",) * 3:
        return None
    if lab.robot != "manual" or lab.pose == "simulated" or lab.acquisition != "nidaq":
        raise ConfigError(f"lab: acquisition/pose/robot = {'/'.join(roles)} is not supported; "
                          "use simulated/simulated/simulated or nidaq/aruco|bag/manual")
    from ugw_slam.io.adapters.manual import ManualRobot, ManualSettings
    from ugw_slam.io.adapters.nidaq import NidaqAcquisition, NidaqSettings

    offset = (config.robot.sensor_offset_x, config.robot.sensor_offset_y)
    if lab.pose == "aruco":
        from ugw_slam.io.adapters.aruco import (
            ArucoPoseSource,
            ArucoSettings,
            camera_frames,
            image_frames,
        )

        table = lab.tables.get("aruco", {})
        settings = lab.settings("aruco", ArucoSettings, exclude=("camera", "images"))
        frames = (image_frames(table["images"]) if "images" in table
                  else camera_frames(table.get("camera", 0)))
        tracker: PoseSource = ArucoPoseSource(settings, frames)
    else:
        from ugw_slam.io.adapters.bag import BagPoseSource, BagSettings

        tracker = BagPoseSource(lab.settings("bag", BagSettings))
    manual = lab.settings("manual", ManualSettings)
    robot = ManualRobot(tracker, offset, manual)
    sig = config.signal
    acquisition = NidaqAcquisition.with_tone_burst(lab.settings("nidaq", NidaqSettings),
                                                   sig.center_frequency, sig.cycles)
    return LiveAdapters(acquisition, tracker, robot, offset, poll_period=manual.poll_period,
                        goal_timeout=manual.timeout, close=acquisition.close,
                        names=f"{lab.acquisition}/{lab.pose}/{lab.robot}")


__all__ = ["FAULT_STOPS", "LiveAdapters", "LiveOptions", "LiveResult", "LiveRun",
           "STOP_INTERRUPTED", "lab_adapters", "lawnmower_goals", "plate_goals"]
