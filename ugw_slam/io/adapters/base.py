"""The three adapter roles: acquisition, pose source and robot (typing.Protocol each).

Times are seconds on the adapter's clock (`time.monotonic()` for hardware, a
`SimulatedClock` for the twins); the recorder subtracts the first timestamp to get the
dataset's "seconds since start". Poses are (x, y, yaw) of the robot's rotation centre in the
plate frame (origin at the plate's bottom-left corner, x along the long side), metres and
radians; goals are sensor positions (x, y) in the same frame.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.registry import Registry


@dataclass(frozen=True)
class Acquired:
    """One received record z(t) (float64 volts or arbitrary units) sampled at `sampling_rate`."""

    signal: NDArray[np.float64]
    sampling_rate: float
    timestamp: float


class PoseQuality(enum.Enum):
    """GOOD: full tracker solution; DEGRADED: usable but partial (missing tags, cached
    reference, high reprojection error); LOST: no pose (the pose is NaN)."""

    GOOD = "good"
    DEGRADED = "degraded"
    LOST = "lost"


@dataclass(frozen=True)
class PoseReading:
    """Latest robot pose (x, y, yaw) in the plate frame with its timestamp and quality."""

    pose: NDArray[np.float64]
    timestamp: float
    quality: PoseQuality
    info: dict[str, float] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return self.quality is not PoseQuality.LOST


class RobotState(enum.Enum):
    IDLE = "idle"
    MOVING = "moving"
    ARRIVED = "arrived"
    STOPPED = "stopped"
    ERROR = "error"


@dataclass(frozen=True)
class RobotStatus:
    """What a robot reports: its state, the current goal (sensor x, y), and a short message."""

    state: RobotState
    goal: tuple[float, float] | None = None
    distance_to_goal: float | None = None
    message: str = ""


@runtime_checkable
class Acquisition(Protocol):
    """Fire one burst and return the received record."""

    def acquire(self) -> Acquired: ...


@runtime_checkable
class PoseSource(Protocol):
    """The most recent robot pose from an external tracker."""

    def latest(self) -> PoseReading: ...


#: the acquisitions and pose sources a lab TOML may name (lab.acquisition, lab.pose); a
#: component's factory is its adapter class (or a stand-in that imports it when called)
ACQUISITION_REGISTRY: Registry[Acquisition] = Registry("acquisition", "lab.acquisition")
POSE_SOURCE_REGISTRY: Registry[PoseSource] = Registry("pose_source", "lab.pose")


@runtime_checkable
class Robot(Protocol):
    """Drive the sensor to a goal (plate frame), stop, and report status; go_to returns at once
    and the caller polls status() until ARRIVED."""

    def go_to(self, goal: tuple[float, float]) -> None: ...

    def stop(self) -> None: ...

    def status(self) -> RobotStatus: ...

