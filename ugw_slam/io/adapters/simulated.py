"""Simulated twins of the three adapters, sharing one deterministic `SimulatedClock`.

- `SimulatedAcquisition` returns z(t) from a supplied signal function (e.g. a closure over
  `PulseEchoSimulator.measure` at the robot's current sensor position);
- `SimulatedPoseSource` returns a supplied true pose with Gaussian tracker noise and
  dropouts (LOST readings with a NaN pose);
- `SimulatedRobot` is a unicycle that turns in place and drives straight so that its sensor,
  at `sensor_offset` in the robot frame, reaches the goal; each `status()` poll advances the
  clock by `dt`, so a poll loop is a fixed-step simulation that runs anywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError, SignalError
from ugw_slam.core.geometry import sensor_position, wrap_angle
from ugw_slam.io.adapters.base import (
    ACQUISITION_REGISTRY,
    POSE_SOURCE_REGISTRY,
    Acquired,
    PoseQuality,
    PoseReading,
    RobotState,
    RobotStatus,
)


class SimulatedClock:
    """Simulated seconds; only `advance` moves it."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def advance(self, dt: float) -> None:
        if not dt >= 0.0:
            raise ValueError(f"clock: dt must be >= 0, got {dt!r}")
        self._t += float(dt)


@ACQUISITION_REGISTRY.register("simulated")
class SimulatedAcquisition:
    """Acquisition twin: `signal_function(t)` gives the record; the clock advances by
    `record_duration` per acquisition."""

    def __init__(self, signal_function: Callable[[float], ArrayLike], sampling_rate: float,
                 clock: SimulatedClock, record_duration: float = 0.0) -> None:
        if not (math.isfinite(sampling_rate) and sampling_rate > 0):
            raise SignalError(f"sampling_rate must be positive, got {sampling_rate!r}")
        self.signal_function = signal_function
        self.sampling_rate = float(sampling_rate)
        self.clock = clock
        self.record_duration = float(record_duration)

    def acquire(self) -> Acquired:
        t = self.clock.now()
        z = np.asarray(self.signal_function(t), dtype=np.float64)
        if z.ndim != 1 or z.size == 0 or not np.all(np.isfinite(z)):
            raise SignalError(f"simulated signal must be a finite 1-D array, got shape {z.shape}")
        self.clock.advance(self.record_duration)
        return Acquired(signal=z, sampling_rate=self.sampling_rate, timestamp=t)


@POSE_SOURCE_REGISTRY.register("simulated")
class SimulatedPoseSource:
    """Pose-source twin: `pose_function(t)` plus N(0, σ²) noise; LOST with `dropout_rate`."""

    def __init__(self, pose_function: Callable[[float], ArrayLike], clock: SimulatedClock,
                 rng: np.random.Generator, position_noise: float = 0.0,
                 yaw_noise: float = 0.0, dropout_rate: float = 0.0) -> None:
        if not (position_noise >= 0 and yaw_noise >= 0 and 0.0 <= dropout_rate <= 1.0):
            raise GeometryError(f"pose source: noise must be >= 0 and dropout_rate in [0, 1], "
                                f"got {position_noise}, {yaw_noise}, {dropout_rate}")
        self.pose_function = pose_function
        self.clock = clock
        self.rng = rng
        self.position_noise = float(position_noise)
        self.yaw_noise = float(yaw_noise)
        self.dropout_rate = float(dropout_rate)

    def latest(self) -> PoseReading:
        t = self.clock.now()
        if self.dropout_rate and self.rng.random() < self.dropout_rate:
            return PoseReading(np.full(3, np.nan), t, PoseQuality.LOST)
        pose = np.asarray(self.pose_function(t), dtype=np.float64).copy()
        if pose.shape != (3,):
            raise GeometryError(f"pose_function must return (x, y, yaw), got shape {pose.shape}")
        pose += self.rng.normal(0.0, 1.0, 3) * (self.position_noise, self.position_noise,
                                                self.yaw_noise)
        pose[2] = wrap_angle(pose[2])
        return PoseReading(pose, t, PoseQuality.GOOD)


@dataclass(frozen=True)
class SimulatedRobotSettings:
    """Kinematic limits of the unicycle twin (SI units)."""

    max_speed: float = 0.1
    max_turn_rate: float = math.radians(45.0)
    dt: float = 0.1
    tolerance: float = 0.002


class SimulatedRobot:
    """Unicycle twin: turn in place towards the heading whose straight line carries the sensor
    through the goal, then drive; back up first when the goal is within the sensor's reach
    circle. Every `status()` poll advances the shared clock by `settings.dt`."""

    def __init__(self, pose: ArrayLike, clock: SimulatedClock,
                 sensor_offset: tuple[float, float] = (0.32, 0.0),
                 settings: SimulatedRobotSettings | None = None) -> None:
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise GeometryError(f"robot pose must be 3 finite numbers, got {pose!r}")
        self.pose = p.copy()
        self.clock = clock
        self.sensor_offset = (float(sensor_offset[0]), float(sensor_offset[1]))
        self.settings = settings or SimulatedRobotSettings()
        self._goal: NDArray[np.float64] | None = None
        self._state = RobotState.IDLE

    @property
    def sensor_xy(self) -> NDArray[np.float64]:
        return sensor_position(self.pose, self.sensor_offset)

    def go_to(self, goal: tuple[float, float]) -> None:
        g = np.asarray(goal, dtype=np.float64)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise GeometryError(f"robot goal must be two finite numbers, got {goal!r}")
        self._goal = g
        self._state = RobotState.MOVING

    def stop(self) -> None:
        if self._state is RobotState.MOVING:
            self._state = RobotState.STOPPED

    def _heading_and_run(self) -> tuple[float, float]:
        """Heading ψ with R(-ψ)(goal - c) = (s + o_x, o_y) and the run s along it."""
        assert self._goal is not None
        g = self._goal - self.pose[:2]
        dist = float(np.hypot(*g))
        ox, oy = self.sensor_offset
        if dist <= abs(oy) + 1e-9:
            return float(self.pose[2]), dist - abs(oy) - 1e-3
        phi = math.atan2(g[1], g[0])
        psi = phi - math.asin(oy / dist)
        return psi, dist * math.cos(phi - psi) - ox

    def _step(self) -> None:
        s = self.settings
        psi, run = self._heading_and_run()
        if run < 0.0:  # goal inside the sensor's reach circle: move the centre away from it
            self._leave_reach_circle(-run)
            return
        turn = float(wrap_angle(psi - self.pose[2]))
        max_turn = s.max_turn_rate * s.dt
        if abs(turn) > 1e-9:
            self.pose[2] = wrap_angle(self.pose[2] + float(np.clip(turn, -max_turn, max_turn)))
            return
        step = min(run, s.max_speed * s.dt)
        self.pose[:2] += step * np.array([math.cos(psi), math.sin(psi)])

    def _leave_reach_circle(self, short: float) -> None:
        """Drive along the heading, forwards or backwards, whichever takes the centre away
        from the goal, by `short` + 5 mm (capped by the speed); a goal beside the robot is
        first turned to face, since driving then hardly changes the distance (driving by
        only `short` used to leave a run of -1e-12 m and back up by nothing for ever)."""
        s = self.settings
        g = self._goal - self.pose[:2]
        dist = float(np.hypot(*g))
        heading = np.array([math.cos(self.pose[2]), math.sin(self.pose[2])])
        along = float(g @ heading) / dist if dist > 1e-9 else -1.0
        if abs(along) < 0.5:
            turn = float(wrap_angle(math.atan2(g[1], g[0]) - self.pose[2]))
            max_turn = s.max_turn_rate * s.dt
            self.pose[2] = wrap_angle(self.pose[2] + float(np.clip(turn, -max_turn, max_turn)))
            return
        step = min(short + 0.005, s.max_speed * s.dt)
        self.pose[:2] -= math.copysign(step, along) * heading

    def status(self) -> RobotStatus:
        goal = None if self._goal is None else (float(self._goal[0]), float(self._goal[1]))
        if self._state is RobotState.MOVING:
            self._step()
            self.clock.advance(self.settings.dt)
        dist = None if self._goal is None else float(np.hypot(*(self.sensor_xy - self._goal)))
        if self._state is RobotState.MOVING and dist is not None \
                and dist <= self.settings.tolerance:
            self._state = RobotState.ARRIVED
        return RobotStatus(self._state, goal, dist)
