"""Simulated robots driven towards a sensor goal, and the pose source they report to.

- `ParticleRobot`: the thesis' particle, the sensor is the robot (offset 0); it moves the
  sensor straight at the goal.
- `UnicycleRobot`: a differential-drive body with the sensor at a fixed offset in the robot
  frame (32 cm ahead on the lab robot), the sensor point steered straight at the goal.

Both integrate in small steps, return the true sensor positions they passed (the simulated
world, explorer.sim.world, keeps the smallest true edge distance of the run) and report their
true pose to a `SimulatedTracker`, which may add Gaussian position noise (thesis mode: an
external tracker), or their motion to a `WheelOdometry`, which reports drifting increments
(SLAM mode: no tracker; its docstring gives the error model).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import BackendConfig, RobotConfig
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import as_points, robot_position, sensor_position, wrap_angle
from ugw_slam.core.registry import Registry
from ugw_slam.core.se2 import between

FloatArray = NDArray[np.float64]

#: correlation length ℓ_c of the random odometry error [m] (`WheelOdometry`)
SLIP_LENGTH = 0.01


@dataclass(frozen=True)
class Motion:
    """Result of one drive command: sensor path length and the true sensor positions."""

    travelled: float
    sensor_path: FloatArray  # (M, 2), including the start and the end


class RobotModel(Protocol):
    """A simulated robot body (not the hardware `ugw_slam.io.adapters.base.Robot`)."""

    pose: FloatArray            # true (x, y, yaw) of the rotation centre
    sensor_offset: FloatArray   # (2,) in the robot frame

    @property
    def sensor_xy(self) -> FloatArray: ...

    def drive(self, target: ArrayLike, max_travel: float,
              rng: np.random.Generator) -> Motion:
        """Move the sensor towards `target` by at most `max_travel` of sensor path."""
        ...


@dataclass
class ParticleRobot:
    """The sensor itself, moving straight at its goal (slip scales the step, adds drift)."""

    pose: FloatArray
    slip_noise: float = 0.0
    sensor_offset: FloatArray = field(default_factory=lambda: np.zeros(2))

    @property
    def sensor_xy(self) -> FloatArray:
        return self.pose[:2].copy()

    def drive(self, target: ArrayLike, max_travel: float,
              rng: np.random.Generator) -> Motion:
        start = self.sensor_xy
        step = as_points(target, "target")[0] - start
        dist = float(np.hypot(*step))
        if dist <= 0.0 or max_travel <= 0.0:
            return Motion(0.0, np.stack([start, start]))
        move = step * min(1.0, max_travel / dist)
        if self.slip_noise > 0.0:
            along, across = rng.normal(0.0, self.slip_noise, 2)
            move = move * (1.0 + along) + np.array([-move[1], move[0]]) * across
        end = start + move
        self.pose = np.array([end[0], end[1], self.pose[2]])
        return Motion(float(np.hypot(*move)), np.stack([start, end]))


@dataclass
class UnicycleRobot:
    """Differential drive with the sensor at `sensor_offset` (robot frame), bounded v, ω.

    The sensor point is steered directly: with offset (a, b), ṡ = J(θ)(v, ω) with det J = a,
    so for a ≠ 0 the wheel command that moves the sensor straight at the goal is J⁻¹ u; it is
    scaled down as a whole to respect the speed and turn-rate bounds, which keeps the sensor
    on the straight segment. Wheel slip multiplies the executed v and ω by (1 + N(0, slip²)).
    """

    pose: FloatArray
    sensor_offset: FloatArray
    max_speed: float = 0.1
    max_turn_rate: float = np.deg2rad(45.0)
    slip_noise: float = 0.0
    dt: float = 0.05
    time: float = 0.0

    def __post_init__(self) -> None:
        self.sensor_offset = np.asarray(self.sensor_offset, dtype=float)
        if abs(self.sensor_offset[0]) < 1e-6 and abs(self.sensor_offset[1]) > 1e-6:
            raise ConfigError("robot.sensor_offset_x: a unicycle needs the sensor ahead of or "
                              "behind the axle (offset_x != 0) when offset_y != 0")

    @property
    def sensor_xy(self) -> FloatArray:
        return sensor_position(self.pose, self.sensor_offset)

    def _command(self, velocity: FloatArray) -> tuple[float, float]:
        """Wheel command (v, ω) giving the sensor the velocity `velocity`, within bounds."""
        a, b = self.sensor_offset
        th = self.pose[2]
        c, s = np.cos(th), np.sin(th)
        if abs(a) < 1e-6:  # sensor on the axle: turn towards the goal, then drive
            err = wrap_angle(np.arctan2(velocity[1], velocity[0]) - th)
            speed = float(np.hypot(*velocity))
            omega = float(np.clip(err / self.dt, -self.max_turn_rate, self.max_turn_rate))
            v = speed * max(np.cos(err), 0.0) if abs(err) < 0.05 else 0.0
            return min(v, self.max_speed), omega
        jac = np.array([[c, -a * s - b * c], [s, a * c - b * s]])
        v, omega = np.linalg.solve(jac, velocity)
        scale = min(1.0, self.max_speed / max(abs(v), 1e-12),
                    self.max_turn_rate / max(abs(omega), 1e-12))
        return float(v * scale), float(omega * scale)

    def _integrate(self, v: float, omega: float, dt: float) -> None:
        x, y, th = self.pose
        if abs(omega) < 1e-9:
            x, y = x + v * dt * np.cos(th), y + v * dt * np.sin(th)
        else:
            x += v / omega * (np.sin(th + omega * dt) - np.sin(th))
            y -= v / omega * (np.cos(th + omega * dt) - np.cos(th))
        self.pose = np.array([x, y, float(wrap_angle(th + omega * dt))])
        self.time += dt

    def drive(self, target: ArrayLike, max_travel: float,
              rng: np.random.Generator) -> Motion:
        goal = as_points(target, "target")[0]
        path = [self.sensor_xy]
        travelled = 0.0
        for _ in range(10_000):
            here = path[-1]
            to_goal = goal - here
            remaining = min(float(np.hypot(*to_goal)), max_travel - travelled)
            if remaining <= 1e-4:
                break
            speed = min(self.max_speed, remaining / self.dt)
            v, omega = self._command(to_goal / np.hypot(*to_goal) * speed)
            if self.slip_noise > 0.0:
                v, omega = np.array([v, omega]) * (1.0 + rng.normal(0.0, self.slip_noise, 2))
            self._integrate(v, omega, self.dt)
            path.append(self.sensor_xy)
            travelled += float(np.hypot(*(path[-1] - here)))
        return Motion(travelled, np.array(path))


#: the simulated robots robot.kind may name; each is built by
#: ``factory(config, sensor_xy, yaw)`` with its sensor at `sensor_xy`
ROBOT_REGISTRY: Registry[RobotModel] = Registry("robot", "robot.kind")


@dataclass
class SimulatedTracker:
    """The simulated external tracker: the robot's true pose plus optional position noise
    drawn from `rng`, and the true heading (an AR tag gives the yaw with the position); not
    the hardware `ugw_slam.io.adapters.base.PoseSource`."""

    robot: RobotModel
    noise: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def pose(self) -> FloatArray:
        p = np.array(self.robot.pose, dtype=float)
        if self.noise > 0.0:
            p[:2] += self.rng.normal(0.0, self.noise, 2)
        return p

    def sensor_xy(self) -> FloatArray:
        return sensor_position(self.pose(), self.robot.sensor_offset)

    def heading(self) -> float:
        return float(self.robot.pose[2])


class WheelOdometry:
    """Drifting wheel odometry of one run: per-run scale and heading biases drawn from `rng`
    at construction, per-increment noise drawn in `increment`.

    A crawler's odometry error is mostly systematic (wheel radius, track width, a constant
    slip on the painted steel) with a small random part. For a true increment
    u = (dx, dy, dψ) of the rotation centre, ℓ = |(dx, dy)|, the report is

        û = ((1 + b_s)·dx + ε_x, (1 + b_s)·dy + ε_y, dψ + b_ψ·ℓ + ε_ψ)

    with per-run biases drawn once, b_s ~ N(0, σ_t²) and b_ψ ~ N(0, σ_r²) [rad/m]
    (σ_t = backend.odometry_translation_noise, σ_r = backend.odometry_rotation_noise_deg_per_m),
    and per-increment noise whose variance grows linearly with the distance (a random walk in
    distance, independent of how often the robot reports): ε_x, ε_y ~ N(0, σ_t²·ℓ·ℓ_c),
    ε_ψ ~ N(0, σ_r²·ℓ·ℓ_c + (σ_turn·dψ)²), ℓ_c = SLIP_LENGTH, σ_turn =
    backend.odometry_turn_noise. Over a straight drive of length D the position error along
    the drive then has std σ_t·√(D² + D·ℓ_c) ≈ σ_t·D (5 % of the distance by default) and the
    heading error σ_r·√(D² + D·ℓ_c) ≈ σ_r·D (2°/m): the drift grows with distance, the
    heading part makes the position error grow quadratically, as a real crawler's does.
    """

    def __init__(self, config: BackendConfig, rng: np.random.Generator) -> None:
        self.translation_noise = config.odometry_translation_noise
        self.rotation_noise = np.deg2rad(config.odometry_rotation_noise_deg_per_m)
        self.turn_noise = config.odometry_turn_noise
        self.scale_bias = float(rng.normal(0.0, self.translation_noise))
        self.heading_bias = float(rng.normal(0.0, self.rotation_noise))

    def increment(self, true_from: ArrayLike, true_to: ArrayLike,
                  rng: np.random.Generator) -> FloatArray:
        """Reported increment û (robot frame of `true_from`) for the true motion between the
        two poses."""
        u = between(true_from, true_to)
        length = float(np.hypot(u[0], u[1]))
        eps = rng.normal(0.0, 1.0, 3)
        walk = np.sqrt(length * SLIP_LENGTH)
        sigma_yaw = np.hypot(self.rotation_noise * walk, self.turn_noise * u[2])
        return np.array([
            (1.0 + self.scale_bias) * u[0] + self.translation_noise * walk * eps[0],
            (1.0 + self.scale_bias) * u[1] + self.translation_noise * walk * eps[1],
            u[2] + self.heading_bias * length + sigma_yaw * eps[2]])


@ROBOT_REGISTRY.register("particle")
def place_particle(config: RobotConfig, sensor_xy: FloatArray, yaw: float) -> ParticleRobot:
    """The thesis' particle: the sensor is the robot."""
    return ParticleRobot(np.array([sensor_xy[0], sensor_xy[1], yaw]),
                         slip_noise=config.slip_noise)


@ROBOT_REGISTRY.register("unicycle")
def place_unicycle(config: RobotConfig, sensor_xy: FloatArray, yaw: float) -> UnicycleRobot:
    """A differential drive with the sensor at robot.sensor_offset_x/y."""
    offset = np.array([config.sensor_offset_x, config.sensor_offset_y])
    centre = robot_position(sensor_xy, yaw, offset)
    return UnicycleRobot(np.array([centre[0], centre[1], yaw]), offset,
                         max_speed=config.max_speed,
                         max_turn_rate=np.deg2rad(config.max_turn_rate_deg),
                         slip_noise=config.slip_noise)


def make_robot(config: RobotConfig, sensor_xy: ArrayLike, yaw: float = 0.0) -> RobotModel:
    """Place the robot registered as robot.kind so that its sensor is at `sensor_xy` with
    heading `yaw`."""
    s = as_points(sensor_xy, "start")[0]
    return ROBOT_REGISTRY.get(config.kind).factory(config, s, yaw)
