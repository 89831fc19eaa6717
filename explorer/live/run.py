"""The live loop: the exploration engine on the hardware adapters, recording as it goes.

Every decision is the engine's own (explorer.engine.explorer); only the parts differ
(explorer.live.parts). By default every adapter is a simulated twin
(ugw_slam/io/adapters/simulated.py) in the simulated world of the configuration: a unicycle
robot with the simulated robot's sensor offset, a tracker with the noise and dropouts of
config.simulation.tracker_*, and the pulse-echo simulator at the twin's true sensor
position, all on one `SimulatedClock`. `lab_adapters` builds the real ones from a lab TOML.
In the lab there is no true plate: the grid lies around the tracked start, the sensor must
stay inside it, coverage is not reported and the estimated in-plate area is.
KeyboardInterrupt (SIGTERM too, from the command line) stops the run with "interrupted";
whatever ends the run, the robot is stopped and the dataset closed. `record` drives a list
of goals instead of exploring.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from explorer.engine.explorer import Explorer, LoopState
from explorer.engine.localizers import TrackerLocalizer
from explorer.engine.parts import RunStopped
from explorer.engine.progress import CoverageBar
from explorer.engine.result import (
    STOP_INTERRUPTED,
    ExplorationResult,
    exploration_result,
)
from explorer.engine.safeguard import Safeguard
from explorer.live.parts import (
    AdapterMover,
    LiveAdapters,
    LiveOptions,
    LiveSensor,
    LiveTracker,
    read_pose,
)
from explorer.planning.planner import FrontierPlanner, safety_margin
from explorer.planning.strategies import Strategy, make_strategy
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, DatasetError, HardwareError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.estimation.online import online_pipeline
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter, read_dataset
from ugw_slam.mapping.gated import GatedMaps
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import first_layout

FloatArray = NDArray[np.float64]

STOP_PATH_DONE = "path_done"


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
        """`ExplorationResult.to_json` (docs/result-format.md) plus the recording; without
        ground truth (lab) plate_true, coverage and min_edge_distance_m are null."""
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


def _lab_bounds(config: Config, start_xy: FloatArray) -> tuple[GridSpec, Plate]:
    """The maps' first layout around the tracked start (they grow from it), and the lab's
    workspace: the square of half side explorer.lab_half_extent the sensor must stay on."""
    side = 2 * config.explorer.lab_half_extent
    return (first_layout(start_xy, config.mapping.cell_size),
            Plate.rectangle(side, side, 0.0, tuple(start_xy - side / 2)))


class LiveRun:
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
        self.config = config
        self.options = options or LiveOptions()
        self.plate_known = adapters is None
        self.world: Any = None
        prior = None
        if adapters is None:
            from explorer.live.twins import simulated_adapters
            from explorer.sim.world import SimulatedWorld

            self.world = SimulatedWorld(config)
            adapters = simulated_adapters(self.world)
            spec, bounds, prior = self.world.spec, self.world.plate, self.world.prior_map()
            start, rng = self.world.robot.sensor_xy, self.world.plan_rng
            twin = adapters.robot
            true_sensor: Callable[[], FloatArray] = lambda: twin.sensor_xy  # noqa: E731
            heading: Callable[[], float] = lambda: float(twin.pose[2])  # noqa: E731
        else:
            first = read_pose(adapters, self.options)
            if not first.valid:
                raise HardwareError("tracker: no robot pose at the start (waited "
                                    f"{self.options.pose_timeout:g} s); bring the tags into "
                                    "view")
            self._body = np.array(first.pose, dtype=float)
            offset = np.asarray(adapters.sensor_offset, dtype=float)
            start = sensor_position(self._body, offset)
            spec, bounds = _lab_bounds(config, start)
            rng = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(5)[3])
            true_sensor = lambda: sensor_position(self._body, offset)  # noqa: E731
            heading = lambda: float(self._body[2])  # noqa: E731
        if strategy is None:
            strategy = make_strategy(config.explorer.strategy, config, prior=prior)
        self.adapters = adapters
        self.pipeline, self.online = online_pipeline(config)
        self.writer = self._open_dataset(Path(dataset), overwrite, bounds)
        self.maps = GatedMaps(config, spec)
        self.safeguard = Safeguard.from_config(config.explorer, start)
        self.sensor = LiveSensor(adapters, self.options, config, self.pipeline, self.writer,
                                 bounds, true_sensor)
        self.sensor.on_reading = self._track
        self.localizer = TrackerLocalizer(LiveTracker(self.sensor, heading), self.safeguard,
                                          start)
        self.planner = FrontierPlanner(self.maps, strategy, config.explorer,
                                       safety_margin(config), rng)
        self.mover = AdapterMover(adapters, start, self._watch if self.plate_known else None)
        self.observer = observer
        self.engine = Explorer(config.explorer, sensor=self.sensor, localizer=self.localizer,
                               maps=self.maps, planner=self.planner, mover=self.mover,
                               safeguard=self.safeguard, observer=self._observe,
                               propagation=self.online)
        self.state = self.engine.state
        self.area_trace: list[float] = []
        self._path_xy: list[FloatArray] = []       # tracked sensor of each recorded pose
        self._path_echo: list[float | None] = []   # its first echo before the gate
        self._bar: Any = None

    # -- construction -----------------------------------------------------------------
    def _open_dataset(self, path: Path, overwrite: bool, bounds: Plate) -> DatasetWriter:
        from ugw_slam.physics.excitation import tone_burst
        from ugw_slam.physics.material import Material

        cfg = self.config
        sig, mat = cfg.signal, Material.from_config(cfg.material)
        where = ("simulated plate corners " + str(np.round(bounds.corners, 4).tolist())
                 if self.plate_known else "lab run")
        offset = self.adapters.sensor_offset
        meta = DatasetMeta(
            sampling_rate=sig.sampling_rate, center_frequency=sig.center_frequency,
            cycles=sig.cycles, plate_thickness=cfg.plate.thickness, material=cfg.material.name,
            sensor_offset=(float(offset[0]), float(offset[1])),
            description=f"ugw live ({self.adapters.names} adapters): {where}, seed {cfg.seed}",
            longitudinal_velocity=mat.longitudinal_velocity,
            transverse_velocity=mat.transverse_velocity)
        return DatasetWriter(path, meta, tone_burst(sig.center_frequency, sig.cycles,
                                                    sig.sampling_rate),
                             n_samples=self.pipeline.n_samples,
                             ground_truth_corners=bounds.corners if self.plate_known else None,
                             overwrite=overwrite)

    # -- what the parts report --------------------------------------------------------
    def _track(self, reading: Any) -> None:
        """A lab reading moves the tracked body (the sensor position the bounds check)."""
        if not self.plate_known and reading.valid:
            self._body = np.array(reading.pose, dtype=float)

    def _watch(self) -> None:
        """Simulated twins: the closest approach of the true sensor to the plate's edges."""
        self.world.drove(self.world.robot.sensor_xy[None, :])

    def _observe(self, state: LoopState) -> None:
        if self.world is not None:
            self.world.observe(state)
        reading = self.sensor.last
        if reading is not None and reading.valid:
            self._path_xy.append(sensor_position(reading.pose, self.sensor.offset))
            self._path_echo.append(self.engine.log.echo_m[-1])
        labelled = int(np.count_nonzero(self.maps.mapper.in_plate))
        self.area_trace.append(labelled * self.maps.spec.cell**2)
        if self._bar is not None:
            p = self.config.plate
            share = (state.coverage or 0.0 if self.plate_known
                     else self.area_trace[-1] / (p.width * p.height))
            goal = "-" if state.goal is None else f"({state.goal[0]:.2f}, {state.goal[1]:.2f})"
            self._bar.update(share, self.engine.travelled, state.step, f"goal {goal}")
        if self.observer is not None:
            self.observer(state)

    # -- running ----------------------------------------------------------------------
    def run(self, progress: bool = False) -> LiveResult:
        """Explore until a stop reason, a fault or an interrupt."""
        return self._guarded(lambda: self.engine.run().stopped_because, progress, "explore")

    def record(self, goals: Sequence[FloatArray] | FloatArray,
               progress: bool = False) -> LiveResult:
        """Drive the sensor through `goals` (world = tracker frame), measuring every
        explorer.measure_step of travel, without exploration decisions."""
        pts = np.asarray(goals, dtype=float).reshape(-1, 2)
        step = self.config.explorer.measure_step
        engine = self.engine

        def body() -> str:
            stopped = engine.measure()
            for goal in pts:
                engine.state.goal, reached = goal, False
                while not (stopped or reached):
                    moved, reached = self.mover.drive_towards(goal, step)
                    if moved > 0.0:
                        engine.travelled += moved
                        stopped = engine.measure()
                if stopped:
                    return stopped
            return STOP_PATH_DONE

        return self._guarded(body, progress, "record")

    def _guarded(self, body: Callable[[], str], progress: bool, mode: str) -> LiveResult:
        label = "coverage" if self.plate_known else "in-plate area of the stated plate"
        self._bar = CoverageBar(label, self.config.explorer.max_distance, enabled=progress)
        log = self.engine.log
        try:
            stopped = body()
        except KeyboardInterrupt:
            stopped = STOP_INTERRUPTED
        except RunStopped as exc:
            stopped, log.stop_detail = exc.reason, exc.detail
        finally:
            try:
                self.mover.stop()
            finally:
                self._bar.close()
                try:
                    self.writer.close()
                finally:
                    self.adapters.close()
        if stopped == "acquisition_fault" and log.acquisition_faults:
            log.stop_detail = log.acquisition_faults[-1]
        log.stopped_because = stopped
        result = exploration_result(self.config, log, self.maps, self.planner, self.world)
        if self.online is not None:
            result.propagation = self.online.report()
        loop_estimate = result.plate_estimate
        result.plate_estimate = self.final_estimate()
        labelled = int(np.count_nonzero(self.maps.mapper.in_plate))
        return LiveResult(result, self.writer.path, self._recorded(), self.plate_known,
                          labelled * self.maps.spec.cell**2, list(log.acquisition_faults),
                          self.adapters.names, mode, log.stop_detail, self.area_trace,
                          loop_estimate)

    def final_estimate(self) -> Plate | None:
        """M̂ of the recorded run: the mapper rebuilt from its own measurements on the grid
        `ugw process` would size for the recorded path (offline.grid_for_path: tracked
        sensor positions, first echoes before the gate), so that the estimate does not
        depend on where the live grid lay (its centre fixes the beamforming map's r
        lattice, eqs. 3.4–3.5)."""
        from ugw_slam.mapping.mapper import PlateMapper
        from ugw_slam.offline import grid_for_path

        mapper = self.maps.mapper
        if not mapper.count or not self._path_xy:
            return None
        spec = grid_for_path(np.array(self._path_xy), self._path_echo, self.config)
        rebuilt = PlateMapper(self.config, spec, self.config.explorer.grid)
        rebuilt.rebuild(np.array(mapper.positions), mapper.observations)
        est = rebuilt.estimate()
        return None if est is None else est.plate

    def _recorded(self) -> int:
        """Measurements in the closed file (an interrupt inside `append` may leave one more
        complete row than the writer counted)."""
        try:
            return len(read_dataset(self.writer.path))
        except DatasetError:
            return len(self.writer)
