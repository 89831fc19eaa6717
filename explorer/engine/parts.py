"""The parts an `Explorer` is wired from, as protocols, and what they hand each other.

A part is simulated (explorer.sim), hardware (explorer.live) or a wrapper of another part
(fault injection); the engine cannot tell them apart. Any part may end the run safely by
raising `RunStopped` with a stop reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]


class RunStopped(Exception):
    """Ends the run from inside a part with a stop reason (and a detail for the log)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(reason)
        self.reason, self.detail = reason, detail


class Sensor(Protocol):
    """The transducer pair: one received record z(t) per call, and its sensing pipeline."""

    def acquire(self) -> FloatArray:
        """One record at the sensor's position now; may raise HardwareError."""
        ...

    def process(self, signal: ArrayLike) -> EchoObservation:
        """Correlation, envelope and echoes of one record (may raise SignalError)."""
        ...


@dataclass(frozen=True)
class Fix:
    """Where a localizer believes the sensor was when a record was taken.

    `mappable` is False for a position that must not be mapped (a LOST tracker pose or a
    jump); `pose_index` is the pose backend's index of the measurement (-1 without one);
    a non-empty `stop` ends the run (e.g. an estimate off the grid).
    """

    sensor_xy: FloatArray
    mappable: bool = True
    pose_index: int = -1
    stop: str = ""


class Localizer(Protocol):
    """Pose belief: the tracker (ground truth, the thesis) or a SLAM session."""

    sensor_xy: FloatArray      # believed sensor position now (world frame)

    def locate(self, observation: EchoObservation | None, travelled: float) -> Fix:
        """The belief at the record just taken (`observation` None: a refused record);
        `travelled` is the sensor path length so far."""
        ...

    def heading(self) -> float:
        """Believed robot heading [rad]."""
        ...

    def follow(self) -> bool:
        """After the measurement was mapped: keep the maps on the belief; True when they
        were rebuilt."""
        ...

    def finish(self) -> None:
        """End of the run: map at the final belief."""
        ...

    def widen_bound(self) -> bool:
        """No valid frontier: widen the clearance bound that the belief's own distance-scale
        uncertainty narrowed, if any; True when it did (the maps were heard again)."""
        ...


class Mover(Protocol):
    """Drives the sensor; targets are in the believed (world) frame."""

    def drive_towards(self, target: FloatArray, max_travel: float) -> tuple[float, bool]:
        """Move the sensor towards `target` by at most `max_travel` of sensor path; returns
        the travelled length and whether the sensor has reached `target`."""
        ...

    def stop(self) -> None:
        """Stop the robot (idempotent)."""
        ...
