"""Hardware adapters behind small Protocols (see base.py), each with a simulated twin.

`base`, `frames`, `simulated`, `manual` and `lab` import without extras; `nidaq` (nidaqmx,
imported when an acquisition is opened), `aruco` (OpenCV ≥ 5) and `bag` (rosbags) import
their library inside the module, so the core package never needs them. docs/hardware.md
lists the frames, the transform chain and the lab TOML keys.
"""

from ugw_slam.io.adapters.base import (
    Acquired,
    Acquisition,
    PoseQuality,
    PoseReading,
    PoseSource,
    Robot,
    RobotState,
    RobotStatus,
)

__all__ = ["Acquired", "Acquisition", "PoseQuality", "PoseReading", "PoseSource", "Robot",
           "RobotState", "RobotStatus"]
