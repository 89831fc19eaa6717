"""Hardware adapters behind small Protocols (see base.py), each with a simulated twin.

`base`, `frames`, `simulated`, `manual` and `lab` import without extras; `nidaq` (nidaqmx,
imported when an acquisition is opened), `aruco` (OpenCV ≥ 5) and `bag` (rosbags) import
their library inside the module, so the core package never needs them. docs/hardware.md
lists the frames, the transform chain and the lab TOML keys.
"""

from __future__ import annotations

from typing import Any

# importing the adapter modules registers them: the twins first, so they lead the name lists
import ugw_slam.io.adapters.simulated  # noqa: F401
from ugw_slam.io.adapters import nidaq  # noqa: F401
from ugw_slam.io.adapters.base import (
    ACQUISITION_REGISTRY,
    POSE_SOURCE_REGISTRY,
    Acquired,
    Acquisition,
    PoseQuality,
    PoseReading,
    PoseSource,
    Robot,
    RobotState,
    RobotStatus,
)


@POSE_SOURCE_REGISTRY.register("aruco")
def aruco_pose_source(*args: Any, **kwargs: Any) -> PoseSource:
    """ArUco tag bundles seen by a camera: `aruco.ArucoPoseSource` (imports OpenCV)."""
    from ugw_slam.io.adapters.aruco import ArucoPoseSource

    return ArucoPoseSource(*args, **kwargs)


@POSE_SOURCE_REGISTRY.register("bag")
def bag_pose_source(*args: Any, **kwargs: Any) -> PoseSource:
    """Tracker poses replayed from a ROS bag: `bag.BagPoseSource` (imports rosbags)."""
    from ugw_slam.io.adapters.bag import BagPoseSource

    return BagPoseSource(*args, **kwargs)


__all__ = ["ACQUISITION_REGISTRY", "Acquired", "Acquisition", "POSE_SOURCE_REGISTRY",
           "PoseQuality", "PoseReading", "PoseSource", "Robot", "RobotState", "RobotStatus"]
