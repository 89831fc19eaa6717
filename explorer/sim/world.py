"""The simulated world: the true plate, the robot on it, and the parts that touch the truth.

Everything true lives here and nowhere else: the plate (config.plate), the robot's true
pose, the pulse-echo simulator at the true sensor position, the tracker's and the wheel
odometry's view of the true pose, the off-plate check, and the metrics in the true frame
(coverage of the true plate, closest approach to its edges, true trajectory). The deciding
modules see the world only through these parts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from explorer.engine.explorer import LoopState
from explorer.engine.parts import RunStopped
from explorer.planning.envelope import SafetyEnvelope
from explorer.sim.robot import SimulatedTracker, WheelOdometry, make_robot
from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate, plate_to_world, rotation
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import first_layout
from ugw_slam.sensing.observation import EchoObservation
from ugw_slam.simulation.dataset import true_plate
from ugw_slam.simulation.simulator import PulseEchoSimulator

FloatArray = NDArray[np.float64]

STOP_OFF_PLATE = "sensor_off_plate"


def start_position(config: Config) -> FloatArray:
    """explorer.start_x/start_y (plate frame) → world frame."""
    p = config.plate
    return plate_to_world([[config.explorer.start_x, config.explorer.start_y]],
                          np.deg2rad(p.angle_deg), (p.x0, p.y0))[0]


def start_heading_deg(config: Config) -> float:
    """The heading [deg, plate frame] the robot is set down with: explorer.start_heading_deg,
    an input (a user places the robot; the plate is not looked at), or, when it is None,
    uniform in [0, 360) from its own stream of config.seed (the sixth child of the seed's
    SeedSequence, so the other five streams do not change)."""
    given = config.explorer.start_heading_deg
    if given is not None:
        return float(given)
    stream = np.random.SeedSequence(config.seed).spawn(6)[5]
    return float(np.random.default_rng(stream).uniform(0.0, 360.0))


class SimulatedWorld:
    """One simulated run's truth; its random streams are spawned from config.seed."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.plate = true_plate(config)
        self.start = start_position(config)
        self.start_heading_deg = start_heading_deg(config)
        self.robot = make_robot(config.robot, self.start,
                                float(np.deg2rad(self.start_heading_deg + config.plate.angle_deg)))
        envelope = SafetyEnvelope.from_config(config, self.robot.sensor_offset)
        envelope.check_plate()
        envelope.check_start(config.explorer.start_x, config.explorer.start_y)
        self.spec = first_layout(self.start, config.mapping.cell_size)   # the maps grow
        seeds = np.random.SeedSequence(config.seed).spawn(5)
        self.sim_rng, self.robot_rng, self.pose_rng, self.plan_rng, self.odo_rng = (
            np.random.default_rng(s) for s in seeds)
        self.simulator = PulseEchoSimulator.from_config(config, self.plate)
        self._inside: tuple[GridSpec, NDArray[np.bool_]] | None = None
        self.cell_share = self.spec.cell**2 / self.plate.area
        self.min_edge = float(self.plate.signed_distance(self.robot.sensor_xy[None, :])[0])
        self.coverage: list[float] = []
        self.error_coverage: list[float] = []
        self.sensor_xy: list[list[float]] = []
        self.true_poses: list[FloatArray] = []

    def record(self, true_xy: FloatArray) -> FloatArray:
        """One received record z(t) of the pulse-echo simulator with the sensor at `true_xy`."""
        return self.simulator.measure(true_xy, self.sim_rng)

    def tracker(self) -> SimulatedTracker:
        """The external tracker on this world's robot (robot.pose_noise on the position)."""
        return SimulatedTracker(self.robot, self.config.robot.pose_noise, self.pose_rng)

    def prior_map(self) -> Plate:
        """A drawing of the plate, as a user would give the ``prior`` strategy."""
        return self.plate

    # -- what the world measures ----------------------------------------------------------
    def inside(self, spec: GridSpec) -> NDArray[np.bool_]:
        """The cells of layout `spec` whose centre lies on the true plate (kept per layout)."""
        if self._inside is None or self._inside[0] != spec:
            x, y = spec.centers()
            inside = self.plate.contains(np.column_stack([x.ravel(), y.ravel()]))
            self._inside = (spec, inside.reshape(spec.shape))
        return self._inside[1]

    def observe(self, state: LoopState) -> None:
        """After a measurement: coverage of the true plate (eq. 3.18) by the cells labelled
        in-plate, error coverage outside it, and the true sensor position; the state gets
        them for the observers that draw it."""
        labelled = state.mapper.in_plate
        n_in = int(np.count_nonzero(labelled & self.inside(state.mapper.spec)))
        cov = n_in * self.cell_share
        self.coverage.append(float(cov))
        self.error_coverage.append((int(np.count_nonzero(labelled)) - n_in) * self.cell_share)
        xy = self.robot.sensor_xy
        self.sensor_xy.append([float(xy[0]), float(xy[1])])
        state.plate_true, state.coverage, state.trajectory = self.plate, float(cov), self.sensor_xy

    def drove(self, sensor_path: FloatArray) -> None:
        """Keep the closest approach of the true sensor path to the plate's edges."""
        self.min_edge = min(self.min_edge, float(self.plate.signed_distance(sensor_path).min()))

    def true_distance(self) -> float:
        """True distance from the sensor to the nearest edge now."""
        return float(self.plate.signed_distance(self.robot.sensor_xy[None, :])[0])


class SimulatedSensor:
    """The transducers on the true plate: `record` at the true sensor position
    (`SimulatedWorld.record`, or a wrapper of it), refused once the sensor has left the
    plate."""

    def __init__(self, world: SimulatedWorld, pipeline: object,
                 record: Callable[[FloatArray], FloatArray]) -> None:
        self.world = world
        self.pipeline = pipeline
        self.record = record

    def acquire(self) -> FloatArray:
        xy = self.world.robot.sensor_xy
        if not self.world.plate.contains(xy[None, :])[0]:
            raise RunStopped(STOP_OFF_PLATE)
        return self.record(xy)

    def process(self, signal: ArrayLike) -> EchoObservation:
        return self.pipeline.process(signal)  # type: ignore[attr-defined]


class SimulatedOdometry:
    """Drifting wheel odometry (`WheelOdometry`) of the true motion between measurements."""

    def __init__(self, world: SimulatedWorld) -> None:
        self.world = world
        self.wheels = WheelOdometry(world.config.backend, world.odo_rng)
        self.last_true = np.array(world.robot.pose, dtype=float)

    def increment(self) -> FloatArray:
        pose = np.array(self.world.robot.pose, dtype=float)
        u = self.wheels.increment(self.last_true, pose, self.world.odo_rng)
        self.last_true = pose
        self.world.true_poses.append(pose)
        return u


class SimulatedMover:
    """Drives the simulated robot. With a `belief` (SLAM mode) the robot executes the plan
    relative to where it believes it is, so its true path is the plan moved by the
    estimate's error: a target is mapped from the believed to the true frame by the pose
    pair (true, believed) of the last measurement."""

    def __init__(self, world: SimulatedWorld, belief: object | None = None,
                 odometry: SimulatedOdometry | None = None) -> None:
        self.world = world
        self.belief = belief
        self.odometry = odometry

    def to_true(self, point: FloatArray) -> FloatArray:
        if self.belief is None or self.odometry is None or not self.world.true_poses:
            return point
        est = np.asarray(self.belief.pose, dtype=float)  # type: ignore[attr-defined]
        true = self.odometry.last_true
        return rotation(float(est[2] - true[2])).T @ (point - est[:2]) + true[:2]

    def drive_towards(self, target: FloatArray, max_travel: float) -> tuple[float, bool]:
        goal = self.to_true(target)
        robot = self.world.robot
        m = robot.drive(goal, max_travel, self.world.robot_rng)
        self.world.drove(m.sensor_path)
        return m.travelled, bool(np.hypot(*(robot.sensor_xy - goal)) < 1e-3)

    def stop(self) -> None:
        return None
