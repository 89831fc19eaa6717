"""Simulated robots: particle and unicycle with a sensor offset, pose source."""

import numpy as np
import pytest

from explorer.sim.robot import ParticleRobot, SimulatedTracker, UnicycleRobot, make_robot
from ugw_slam.core.config import RobotConfig
from ugw_slam.core.errors import ConfigError


def test_particle_moves_straight_by_the_step():
    robot = make_robot(RobotConfig(kind="particle"), (0.2, 0.2))
    assert isinstance(robot, ParticleRobot)
    m = robot.drive((1.0, 0.8), 0.05, np.random.default_rng(0))
    assert m.travelled == pytest.approx(0.05)
    np.testing.assert_allclose(robot.sensor_xy, [0.24, 0.23])
    m = robot.drive((0.25, 0.23), 1.0, np.random.default_rng(0))   # stops at the target
    np.testing.assert_allclose(robot.sensor_xy, [0.25, 0.23])
    assert m.travelled == pytest.approx(0.01)


def test_unicycle_sensor_goes_straight_sideways_within_bounds():
    cfg = RobotConfig(kind="unicycle", sensor_offset_x=0.32, max_speed=0.1,
                      max_turn_rate_deg=45.0)
    robot = make_robot(cfg, (0.5, 0.5), yaw=0.0)
    assert isinstance(robot, UnicycleRobot)
    np.testing.assert_allclose(robot.pose, [0.18, 0.5, 0.0])
    np.testing.assert_allclose(robot.sensor_xy, [0.5, 0.5])
    travelled = 0.0
    path = [robot.sensor_xy]
    for _ in range(15):                                  # 15 x 2 cm to the left of the robot
        m = robot.drive((0.5, 0.8), 0.02, np.random.default_rng(0))
        travelled += m.travelled
        path.append(m.sensor_path)
    pts = np.vstack(path)
    np.testing.assert_allclose(robot.sensor_xy, [0.5, 0.8], atol=2e-3)
    assert travelled == pytest.approx(0.3, abs=3e-3)
    assert np.abs(pts[:, 0] - 0.5).max() < 3e-3          # the sensor path stays on the segment
    # the turn-rate bound: 45°/s, sideways sensor speed at most 0.32 m · 0.785 rad/s
    assert robot.time >= 0.3 / 0.1 - 1e-9


def test_unicycle_slip_is_seeded():
    cfg = RobotConfig(kind="unicycle", slip_noise=0.1)

    def run(seed):
        r = make_robot(cfg, (0.5, 0.5))
        rng = np.random.default_rng(seed)
        for _ in range(10):
            r.drive((1.0, 0.7), 0.02, rng)
        return r.sensor_xy

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))


def test_pose_source_noise():
    robot = make_robot(RobotConfig(kind="particle"), (0.2, 0.2))
    np.testing.assert_array_equal(SimulatedTracker(robot).sensor_xy(), [0.2, 0.2])
    tracker = SimulatedTracker(robot, 0.01, np.random.default_rng(1))
    noisy = np.array([tracker.sensor_xy() for _ in range(2000)])
    assert tracker.heading() == robot.pose[2]
    assert noisy.std(axis=0) == pytest.approx([0.01, 0.01], rel=0.1)


def test_unicycle_needs_forward_offset_for_lateral_sensor():
    with pytest.raises(ConfigError, match="sensor_offset_x"):
        make_robot(RobotConfig(kind="unicycle", sensor_offset_x=0.0, sensor_offset_y=0.1),
                   (0.2, 0.2))
