"""One acquisition: what the adapters produce and what a dataset stores per row."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from ugw_slam.io.adapters.base import Acquired, PoseReading


@dataclass(frozen=True)
class Measurement:
    """Received signal z(t) with its time and, when known, the tracked and odometry poses.

    `time` is in seconds since the start of the run; `pose` is the robot pose (x, y, yaw) in
    the plate frame from the external tracker; `odometry` is the wheel-odometry pose in the
    odometry frame. Either is None where unknown (a NaN row in the dataset).
    """

    time: float
    signal: NDArray[np.floating]
    pose: NDArray[np.float64] | None = None
    odometry: NDArray[np.float64] | None = None


def measurement_from(acquired: Acquired, reading: PoseReading | None, start_time: float,
                     odometry: ArrayLike | None = None) -> Measurement:
    """Row for the dataset from one acquisition and the tracker reading taken with it.

    Time is the acquisition's timestamp minus `start_time` (the run's first timestamp); a
    LOST (or missing) reading becomes pose None, i.e. a NaN row in the file.
    """
    pose = None if reading is None or not reading.valid else np.asarray(reading.pose, float)
    odo = None if odometry is None else np.asarray(odometry, dtype=float)
    return Measurement(time=acquired.timestamp - start_time, signal=acquired.signal, pose=pose,
                       odometry=odo)
