"""The engine's parts on the hardware adapters (ugw_slam.io.adapters).

- `LiveSensor`: reads the tracker before each record (the robot stands still between goals;
  LOST readings are waited out for `LiveOptions.pose_timeout`), fires the acquisition
  adapter, casts the record to float32 (what the dataset stores, so the live estimate is
  computed from exactly the recorded data) and appends the measurement (record, tracked pose
  or a NaN row when LOST, time since the first acquisition) to the format-v1 dataset, which
  flushes it.
- `LiveTracker`: the sensor position pose ∘ sensor_offset of that reading (NaN when LOST).
- `AdapterMover`: the goal-based robot adapter; the next goal is at most Δ further along
  the planned segment, `go_to(goal)`, then `status()` is polled until ARRIVED. ERROR stops
  the run with "robot_fault", STOPPED/IDLE with "robot_stopped", no arrival within the goal
  timeout with "robot_timeout".
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from explorer.engine.parts import RunStopped
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.io.adapters.base import (
    Acquired,
    Acquisition,
    PoseReading,
    PoseSource,
    Robot,
    RobotState,
)
from ugw_slam.io.dataset import DatasetWriter
from ugw_slam.io.measurement import measurement_from
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

STOP_OFF_PLATE = "sensor_off_plate"
STOP_ROBOT_FAULT = "robot_fault"
STOP_ROBOT_STOPPED = "robot_stopped"
STOP_ROBOT_TIMEOUT = "robot_timeout"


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


def read_pose(adapters: LiveAdapters, options: LiveOptions) -> PoseReading:
    """The tracker's reading; LOST readings are waited out for up to options.pose_timeout,
    then the last (LOST) one is returned."""
    start = adapters.now()
    while True:
        reading = adapters.pose_source.latest()
        if reading.valid or adapters.now() - start >= options.pose_timeout:
            return reading
        adapters.wait(options.pose_poll)


class LiveSensor:
    """Acquisition adapter + sensing pipeline, recording every record with its pose.

    `true_sensor` gives the sensor position the off-plate check uses (the twin's true one in
    simulation, the last tracked one in the lab) and `bounds` the plate it must stay on (the
    simulated plate, or in the lab the square inside the grid).
    """

    def __init__(self, adapters: LiveAdapters, options: LiveOptions, config: Config,
                 pipeline: object, writer: DatasetWriter, bounds: Plate,
                 true_sensor: Callable[[], FloatArray]) -> None:
        self.adapters, self.options, self.config = adapters, options, config
        self.pipeline, self.writer, self.bounds = pipeline, writer, bounds
        self.true_sensor = true_sensor
        self.offset = np.asarray(adapters.sensor_offset, dtype=float)
        self.reading: PoseReading | None = None     # read for the record being taken
        self.last: PoseReading | None = None        # read for the last record taken
        self.on_reading: Callable[[PoseReading], None] | None = None
        self._t0: float | None = None

    def acquire(self) -> FloatArray:
        if self.reading is None:   # once per measurement, not again on a retry
            self.reading = read_pose(self.adapters, self.options)
            if self.on_reading is not None:
                self.on_reading(self.reading)
        if not self.bounds.contains(self.true_sensor()[None, :])[0]:
            raise RunStopped(STOP_OFF_PLATE)
        got = self.adapters.acquisition.acquire()
        z = np.asarray(got.signal, dtype=np.float32)
        sig = self.config.signal
        if abs(got.sampling_rate - sig.sampling_rate) > 1e-9 * sig.sampling_rate:
            raise ConfigError(f"signal.sampling_rate: the acquisition samples at "
                              f"{got.sampling_rate:g} Hz but the config says "
                              f"{sig.sampling_rate:g} Hz; set them equal")
        n = self.pipeline.n_samples  # type: ignore[attr-defined]
        if z.ndim != 1 or z.size != n:
            raise ConfigError(f"signal.record_duration: the acquisition returned {z.shape} "
                              f"samples, the config asks for {n} "
                              f"({sig.record_duration:g} s); set them equal")
        acquired = Acquired(z, got.sampling_rate, got.timestamp)
        if self._t0 is None:
            self._t0 = acquired.timestamp
        self.writer.append(measurement_from(acquired, self.reading, self._t0))
        self.last, self.reading = self.reading, None
        return z.astype(np.float64)

    def process(self, signal: ArrayLike) -> EchoObservation:
        return self.pipeline.process(signal)  # type: ignore[attr-defined]


class LiveTracker:
    """The sensor position of the reading taken with the last record (NaN when LOST);
    `heading` gives the robot's heading."""

    def __init__(self, sensor: LiveSensor, heading: Callable[[], float]) -> None:
        self.sensor = sensor
        self._heading = heading

    def sensor_xy(self) -> FloatArray:
        reading = self.sensor.last
        if reading is None or not reading.valid:
            return np.full(2, np.nan)
        return sensor_position(reading.pose, self.sensor.offset)

    def heading(self) -> float:
        return float(self._heading())


class AdapterMover:
    """The goal-based robot adapter (module docstring); `watch` sees the polled positions."""

    def __init__(self, adapters: LiveAdapters, start_xy: FloatArray,
                 watch: Callable[[], None] | None = None) -> None:
        self.adapters = adapters
        self.commanded = np.asarray(start_xy, dtype=float)
        self.watch = watch

    def drive_towards(self, target: FloatArray, max_travel: float) -> tuple[float, bool]:
        here = self.commanded
        d = float(np.hypot(*(target - here)))
        if d < 1e-9:
            return 0.0, True
        goal = target if d <= max_travel else here + (target - here) * (max_travel / d)
        reached = bool(np.hypot(*(goal - target)) < 1e-3)  # within 1 mm, as simulated
        a = self.adapters
        a.robot.go_to((float(goal[0]), float(goal[1])))
        started = a.now()
        while True:
            st = a.robot.status()
            if self.watch is not None:
                self.watch()
            if st.state is RobotState.ARRIVED:
                break
            if st.state is RobotState.ERROR:
                raise RunStopped(STOP_ROBOT_FAULT, st.message)
            if st.state is not RobotState.MOVING:
                raise RunStopped(STOP_ROBOT_STOPPED, st.message or st.state.value)
            if a.goal_timeout is not None and a.now() - started > a.goal_timeout:
                raise RunStopped(STOP_ROBOT_TIMEOUT, f"goal ({goal[0]:.3f}, {goal[1]:.3f}) "
                                                     f"not reached within {a.goal_timeout:g} s")
            if a.poll_period:
                a.wait(a.poll_period)
        self.commanded = np.asarray(goal, dtype=float)
        return float(np.hypot(*(goal - here))), reached

    def stop(self) -> None:
        self.adapters.robot.stop()
