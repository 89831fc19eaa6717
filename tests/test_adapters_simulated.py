"""Simulated adapter twins and the manual (operator-driven) robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ugw_slam.core.errors import GeometryError, SignalError
from ugw_slam.core.geometry import sensor_position
from ugw_slam.io.adapters import Acquisition, PoseQuality, PoseSource, Robot, RobotState
from ugw_slam.io.adapters.manual import ManualRobot, ManualSettings, VelocityDrive
from ugw_slam.io.adapters.simulated import (
    SimulatedAcquisition,
    SimulatedClock,
    SimulatedPoseSource,
    SimulatedRobot,
)


def _drive(robot: SimulatedRobot, goal, max_polls: int = 10_000):
    robot.go_to(goal)
    for _ in range(max_polls):
        st = robot.status()
        if st.state is RobotState.ARRIVED:
            return st
    raise AssertionError("robot did not arrive")


@pytest.mark.parametrize("goal", [(1.0, 0.6), (-0.3, 0.1), (0.3, 0.25), (0.45, -0.1)])
def test_simulated_robot_brings_the_sensor_to_the_goal(goal) -> None:
    clock = SimulatedClock()
    robot = SimulatedRobot((0.2, 0.2, 0.3), clock, sensor_offset=(0.32, 0.05))
    st = _drive(robot, goal)
    assert st.distance_to_goal <= robot.settings.tolerance
    np.testing.assert_allclose(robot.sensor_xy, goal, atol=robot.settings.tolerance)
    assert clock.now() > 0.0
    assert isinstance(robot, Robot)


def test_simulated_robot_speed_limit_and_stop() -> None:
    clock = SimulatedClock()
    robot = SimulatedRobot((0.0, 0.0, 0.0), clock, sensor_offset=(0.0, 0.0))
    _drive(robot, (1.0, 0.0))  # straight ahead: 1 m at 0.1 m/s in 0.1 s steps
    assert clock.now() == pytest.approx(10.0, abs=0.15)
    robot.go_to((2.0, 0.0))
    robot.status()
    robot.stop()
    x = robot.pose[0]
    assert robot.status().state is RobotState.STOPPED and robot.pose[0] == x
    with pytest.raises(GeometryError):
        robot.go_to((math.nan, 0.0))


def test_simulated_pose_source_noise_and_dropouts() -> None:
    clock = SimulatedClock()
    src = SimulatedPoseSource(lambda t: (1.0, 2.0, 0.5), clock, np.random.default_rng(1),
                              position_noise=0.01, yaw_noise=0.02, dropout_rate=0.2)
    readings = [src.latest() for _ in range(4000)]
    lost = [r for r in readings if r.quality is PoseQuality.LOST]
    assert len(lost) / 4000 == pytest.approx(0.2, abs=0.02)
    assert all(np.isnan(r.pose).all() for r in lost)
    good = np.array([r.pose for r in readings if r.valid])
    np.testing.assert_allclose(good.mean(axis=0), (1.0, 2.0, 0.5), atol=2e-3)
    np.testing.assert_allclose(good.std(axis=0), (0.01, 0.01, 0.02), rtol=0.06)
    assert isinstance(src, PoseSource)


def test_simulated_acquisition() -> None:
    clock = SimulatedClock(5.0)
    acq = SimulatedAcquisition(lambda t: np.full(8, t), 1.25e6, clock, record_duration=0.5)
    a, b = acq.acquire(), acq.acquire()
    assert (a.timestamp, b.timestamp, clock.now()) == (5.0, 5.5, 6.0)
    np.testing.assert_array_equal(b.signal, np.full(8, 5.5))
    assert a.sampling_rate == 1.25e6 and isinstance(acq, Acquisition)
    with pytest.raises(SignalError, match="finite 1-D"):
        SimulatedAcquisition(lambda t: [np.nan], 1e6, clock).acquire()


def test_manual_robot_waits_for_the_tracked_sensor() -> None:
    """An 'operator' moves the robot at 5 cm/s toward the goal; arrival within 2 cm."""
    clock = SimulatedClock()
    offset = (0.32, 0.0)
    goal = (0.9, 0.2)

    def operator(t: float):  # robot centre slides along x at 5 cm/s, heading 0
        return (min(0.05 * t, 0.6), 0.2, 0.0)

    src = SimulatedPoseSource(operator, clock, np.random.default_rng(0), dropout_rate=0.1)
    lines: list[str] = []
    updates: list = []
    robot = ManualRobot(src, offset, ManualSettings(tolerance=0.02, poll_period=0.2),
                        show=lines.append, on_update=lambda g, s, d: updates.append(d),
                        sleep=clock.advance, clock=clock.now)
    robot.go_to(goal)
    st = robot.wait()
    assert st.state is RobotState.ARRIVED
    sensor = sensor_position(operator(clock.now()), offset)
    assert math.hypot(sensor[0] - goal[0], sensor[1] - goal[1]) <= 0.02
    assert clock.now() == pytest.approx((0.9 - 0.32 - 0.02) / 0.05, abs=0.25)
    assert lines[0].startswith("next goal: drive the sensor to x = 0.900 m, y = 0.200 m")
    assert lines[-1].startswith("goal reached")
    assert updates and updates[-1] <= 0.02
    timed = ManualRobot(src, offset, ManualSettings(timeout=1.0), show=lines.append,
                        sleep=clock.advance, clock=clock.now)
    timed.go_to((5.0, 5.0))
    assert timed.wait().message == "timeout"


def test_recording_simulated_adapters(tmp_path) -> None:
    """Acquisition + pose source → Measurement → DatasetWriter → read_dataset, with dropouts."""
    from ugw_slam.io.dataset import DatasetMeta, DatasetWriter, read_dataset
    from ugw_slam.io.measurement import measurement_from

    clock = SimulatedClock(100.0)
    robot = SimulatedRobot((0.2, 0.2, 0.0), clock)
    acq = SimulatedAcquisition(lambda t: np.sin(np.arange(32) + t), 1.25e6, clock, 0.01)
    src = SimulatedPoseSource(lambda t: robot.pose, clock, np.random.default_rng(2),
                              dropout_rate=0.3)
    meta = DatasetMeta(1.25e6, 100e3, 2, 0.006, "steel", (0.32, 0.0))
    robot.go_to((0.9, 0.5))
    expected = []
    with DatasetWriter(tmp_path / "live.h5", meta, [1.0]) as w:
        t0 = clock.now()
        for _ in range(20):
            for _ in range(5):
                robot.status()
            reading = src.latest()
            m = measurement_from(acq.acquire(), reading, t0)
            w.append(m)
            expected.append((m.time, None if m.pose is None else m.pose.copy()))
    ds = read_dataset(tmp_path / "live.h5")
    assert len(ds) == 20 and ds.time[0] == pytest.approx(0.5)  # 5 robot polls of 0.1 s
    np.testing.assert_allclose(ds.time, [e[0] for e in expected])
    lost = [e[1] is None for e in expected]
    assert 0 < sum(lost) < 20
    np.testing.assert_array_equal(np.isnan(ds.pose[:, 0]), lost)
    np.testing.assert_array_equal(ds.pose[~np.array(lost)],
                                  [e[1] for e in expected if e[1] is not None])


def test_velocity_drive_protocol_is_structural() -> None:
    class Twist:
        def __init__(self) -> None:
            self.sent = []

        def send_velocity(self, linear: float, angular: float) -> None:
            self.sent.append((linear, angular))

        def stop(self) -> None:
            self.sent.append((0.0, 0.0))

    assert isinstance(Twist(), VelocityDrive)


def test_robot_twin_reaches_goals_on_and_inside_the_sensor_reach_circle() -> None:
    """Goals at 0–0.64 m from the centre (the sensor sits 0.32 m ahead), in any direction:
    each is reached within 2 mm and 20 000 polls (the old twin backed up by ~0 for ever on
    26 of these 300 goals)."""
    rng = np.random.default_rng(0)
    for k in range(300):
        pose = np.r_[rng.uniform(0, 1, 2), rng.uniform(-np.pi, np.pi)]
        robot = SimulatedRobot(pose, SimulatedClock())
        ang = rng.uniform(-np.pi, np.pi)
        d = rng.choice([0.0, 0.01, 0.02, 0.3, 0.32, 0.33, 0.5, 0.64]) * rng.uniform(0.9, 1.1)
        step = np.array([np.cos(ang), np.sin(ang)])
        goal = pose[:2] + d * step if k % 2 else robot.sensor_xy + 0.02 * step
        robot.go_to((float(goal[0]), float(goal[1])))
        for _ in range(20000):
            if robot.status().state is RobotState.ARRIVED:
                break
        assert robot.status().state is RobotState.ARRIVED, (k, pose, goal)
        assert np.hypot(*(robot.sensor_xy - goal)) <= 0.002
