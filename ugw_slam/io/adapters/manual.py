"""Operator-driven robot (how the thesis experiments were run) and the real-drive interface.

`ManualRobot` shows the operator the next goal as text (and, through `on_update`, feeds a
live plot), then waits until the tracked sensor position, T_P_R · T_R_S from the pose
source, is within `tolerance` of the goal. `VelocityDrive` documents what a real drive (for
example a ROS node publishing geometry_msgs/Twist on ``cmd_vel``) must offer; this repository
does not talk to one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import sensor_position
from ugw_slam.io.adapters.base import PoseSource, RobotState, RobotStatus


@runtime_checkable
class VelocityDrive(Protocol):
    """Interface of a real differential drive (not implemented here).

    `send_velocity(linear, angular)` commands body velocities [m/s, rad/s] in the robot frame
    (x forward, z up), to be held until the next command or a watchdog timeout; a ROS
    implementation publishes them as geometry_msgs/Twist (linear.x, angular.z) on cmd_vel.
    `stop()` commands zero velocity at once. A controller closing the loop on the pose source
    turns it into a `Robot` (go_to / stop / status).
    """

    def send_velocity(self, linear: float, angular: float) -> None: ...

    def stop(self) -> None: ...


@dataclass(frozen=True)
class ManualSettings:
    """`[lab.manual]` of the lab TOML: arrival tolerance [m], poll period [s], wait limit [s]."""

    tolerance: float = 0.02
    poll_period: float = 0.2
    timeout: float | None = None

    def __post_init__(self) -> None:
        if not (self.tolerance > 0 and self.poll_period > 0):
            raise GeometryError(f"lab.manual: tolerance and poll_period must be positive, "
                                f"got {self.tolerance!r}, {self.poll_period!r}")


UpdateHook = Callable[[tuple[float, float], NDArray[np.float64] | None, float | None], None]


class ManualRobot:
    """The operator drives; this class tells them where and notices arrival."""

    def __init__(self, pose_source: PoseSource, sensor_offset: tuple[float, float] = (0.32, 0.0),
                 settings: ManualSettings | None = None, show: Callable[[str], None] = print,
                 on_update: UpdateHook | None = None,
                 sleep: Callable[[float], None] = time.sleep,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.pose_source = pose_source
        self.sensor_offset = sensor_offset
        self.settings = settings or ManualSettings()
        self.show = show
        self.on_update = on_update
        self.sleep = sleep
        self.clock = clock
        self._goal: tuple[float, float] | None = None
        self._state = RobotState.IDLE
        self._lost = False

    def go_to(self, goal: tuple[float, float]) -> None:
        if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
            raise GeometryError(f"robot goal must be two finite numbers, got {goal!r}")
        self._goal = (float(goal[0]), float(goal[1]))
        self._state = RobotState.MOVING
        self.show(f"next goal: drive the sensor to x = {goal[0]:.3f} m, y = {goal[1]:.3f} m "
                  f"(plate frame), within {100 * self.settings.tolerance:.1f} cm")

    def stop(self) -> None:
        if self._state is RobotState.MOVING:
            self._state = RobotState.STOPPED
            self.show("stop: hold the robot where it is")

    def status(self) -> RobotStatus:
        """Read the tracker once; ARRIVED when the sensor is within tolerance of the goal."""
        if self._goal is None or self._state is not RobotState.MOVING:
            return RobotStatus(self._state, self._goal)
        reading = self.pose_source.latest()
        if not reading.valid:
            if not self._lost:
                self.show("tracker lost the robot: keep the tags in view")
            self._lost = True
            if self.on_update:
                self.on_update(self._goal, None, None)
            return RobotStatus(self._state, self._goal, None, "tracker lost")
        self._lost = False
        sensor = sensor_position(reading.pose, self.sensor_offset)
        d = float(np.hypot(sensor[0] - self._goal[0], sensor[1] - self._goal[1]))
        if self.on_update:
            self.on_update(self._goal, sensor, d)
        if d <= self.settings.tolerance:
            self._state = RobotState.ARRIVED
            self.show(f"goal reached: sensor at x = {sensor[0]:.3f} m, y = {sensor[1]:.3f} m "
                      f"({100 * d:.1f} cm off)")
        return RobotStatus(self._state, self._goal, d)

    def wait(self) -> RobotStatus:
        """Poll until ARRIVED or STOPPED, or until `settings.timeout` seconds have passed."""
        start = self.clock()
        while True:
            st = self.status()
            if st.state is not RobotState.MOVING:
                return st
            if self.settings.timeout is not None and \
                    self.clock() - start >= self.settings.timeout:
                return RobotStatus(st.state, st.goal, st.distance_to_goal, "timeout")
            self.sleep(self.settings.poll_period)
