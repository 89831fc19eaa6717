"""Simulated twins of the three adapters, in a simulated world (the default of `ugw live`).

A unicycle twin with the simulated robot's pose and sensor offset, a tracker with the noise
and dropouts of config.simulation.tracker_*, and the pulse-echo simulator at the twin's true
sensor position, all on one `SimulatedClock` and on the world's random streams. The twin
becomes the world's robot, so the world's truth (coverage, closest approach) follows it.
"""

from __future__ import annotations

import numpy as np

from explorer.live.parts import LiveAdapters
from explorer.sim.world import SimulatedWorld
from ugw_slam.io.adapters.simulated import (
    SimulatedAcquisition,
    SimulatedClock,
    SimulatedPoseSource,
    SimulatedRobot,
    SimulatedRobotSettings,
)

#: the twin counts a goal reached within this distance [m]
TWIN_TOLERANCE = 1e-6


def simulated_adapters(world: SimulatedWorld) -> LiveAdapters:
    """The twins on `world`; the world's robot is replaced by the robot twin."""
    cfg = world.config
    clock = SimulatedClock()
    robot = world.robot
    offset = (float(robot.sensor_offset[0]), float(robot.sensor_offset[1]))
    twin = SimulatedRobot(robot.pose, clock, sensor_offset=offset,
                          settings=SimulatedRobotSettings(
                              max_speed=cfg.robot.max_speed,
                              max_turn_rate=float(np.deg2rad(cfg.robot.max_turn_rate_deg)),
                              tolerance=TWIN_TOLERANCE))
    world.robot = twin
    sim = cfg.simulation
    tracker = SimulatedPoseSource(lambda _t: twin.pose, clock, world.pose_rng,
                                  position_noise=sim.tracker_position_noise,
                                  yaw_noise=float(np.deg2rad(sim.tracker_yaw_noise_deg)),
                                  dropout_rate=sim.tracker_dropout_rate)
    acquisition = SimulatedAcquisition(
        lambda _t: world.simulator.measure(twin.sensor_xy, world.sim_rng),
        cfg.signal.sampling_rate, clock, record_duration=cfg.signal.record_duration)
    return LiveAdapters(acquisition, tracker, twin, offset, now=clock.now,
                        wait=clock.advance, poll_period=0.0, goal_timeout=60.0,
                        names="simulated")
