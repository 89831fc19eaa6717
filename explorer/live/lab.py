"""Lab set-ups: the real adapters named by a lab TOML, and the goal lists of `ugw record`.

`lab_adapters` supports all simulated (None: the twins), or robot = manual with
pose = aruco | bag and acquisition = nidaq (docs/hardware.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from explorer.live.parts import LiveAdapters
from explorer.planning.envelope import SafetyEnvelope
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import plate_to_world
from ugw_slam.io.adapters.base import PoseSource
from ugw_slam.io.adapters.lab import LabSettings

FloatArray = NDArray[np.float64]


def lawnmower_goals(config: Config, *, margin: float, spacing: float,
                    simulated: bool) -> FloatArray:
    """Sensor goals of the lawn-mower path (ugw_slam.simulation.dataset) on config.plate: in
    the world frame of the simulated plate, or in the plate (tracker) frame in the lab."""
    from ugw_slam.simulation.dataset import lawnmower_sensor_path

    p = config.plate
    local = lawnmower_sensor_path(p.width, p.height, margin=margin, spacing=spacing,
                                  step=config.explorer.measure_step)[:, :2]
    SafetyEnvelope.from_config(config).check_goals(local, f"--margin {margin:g}: lawn-mower "
                                                          "point")
    if not simulated:
        return local
    return plate_to_world(local, np.deg2rad(p.angle_deg), (p.x0, p.y0))


def plate_goals(config: Config, goals: FloatArray, *, simulated: bool,
                what: str = "goal") -> FloatArray:
    """Goals given in the plate frame → the loop's frame (world for the simulated plate);
    ConfigError before any motion for a goal outside the safe area of the stated plate."""
    SafetyEnvelope.from_config(config).check_goals(goals, what)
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
