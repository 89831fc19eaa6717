"""A synthetic drive for backend tests and benchmarks: a unicycle robot visits waypoints
(turn in place, then drive straight), with drifting odometry and first-echo distances from
the plate geometry. Not the explorer's simulator — a small, fully known data source."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import BackendConfig
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, as_points, sensor_position
from ugw_slam.core.se2 import as_pose, between
from ugw_slam.estimation.base import FloatArray, PoseBackend, as_offset, odometry_sigmas


@dataclass(frozen=True)
class SyntheticDrive:
    """True poses x_1..N, noisy odometry increments u_1..N (u_1 from `start`), echoes d_1..N."""

    start: FloatArray        # (3,) true start pose (known to the backends)
    poses: FloatArray        # (N, 3) true poses at the measurements
    odometry: FloatArray     # (N, 3) measured increments, robot frame
    echoes: FloatArray       # (N,) measured first echo [m]
    outlier: NDArray[np.bool_]  # (N,) True where the echo is an outlier

    @property
    def distance(self) -> float:
        """Travelled path length of the rotation centre [m]."""
        p = np.vstack([self.start[None, :2], self.poses[:, :2]])
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def waypoint_path(start: ArrayLike, waypoints: ArrayLike, step: float,
                  turn_step_deg: float) -> FloatArray:
    """(N, 3) poses: from `start`, turn in place towards each waypoint in steps ≤ turn_step,
    then drive straight in steps ≤ step (the start itself is not included)."""
    pose = as_pose(start, "start")
    out: list[FloatArray] = []
    for w in as_points(waypoints, "waypoints"):
        dx, dy = w - pose[:2]
        heading = math.atan2(dy, dx)
        turn = math.remainder(heading - pose[2], 2 * math.pi)
        n_turn = math.ceil(abs(turn) / math.radians(turn_step_deg))
        for k in range(1, n_turn + 1):
            out.append(np.array([pose[0], pose[1], pose[2] + turn * k / n_turn]))
        length = math.hypot(dx, dy)
        n = math.ceil(length / step)
        for k in range(1, n + 1):
            f = k / n
            out.append(np.array([pose[0] + f * dx, pose[1] + f * dy, heading]))
        pose = np.array([w[0], w[1], heading])
    if not out:
        raise GeometryError("waypoints: the path is empty")
    return np.array(out)


def synthetic_drive(plate: Plate, start: ArrayLike, waypoints: ArrayLike, offset: ArrayLike,
                    noise: BackendConfig, rng: np.random.Generator, *, step: float = 0.02,
                    turn_step_deg: float = 10.0, echo_sigma: float = 0.003,
                    outlier_rate: float = 0.0, outlier_range: tuple[float, float] = (0.02, 1.5),
                    scale_bias: float = 0.0, yaw_bias_deg_per_m: float = 0.0,
                    echo_scale: float = 1.0) -> SyntheticDrive:
    """Drive the waypoints; odometry increments get zero-mean Gaussian errors with the stds of
    `odometry_sigmas(noise)` plus optional systematic errors (translation scaled by
    1 + scale_bias, yaw_bias_deg_per_m·length added to dyaw); the echo is the true
    sensor-to-nearest-edge distance over `echo_scale` (a model whose waves are 1/echo_scale
    times the true speed) + N(0, σ²), replaced by a uniform draw from `outlier_range` for a
    share `outlier_rate`."""
    o = as_offset(offset)
    start = as_pose(start, "start")
    poses = waypoint_path(start, waypoints, step, turn_step_deg)
    sensors = sensor_position(poses, o)
    if not np.all(plate.contains(sensors, margin=0.02)):
        raise GeometryError("waypoints: the sensor leaves the plate (or comes within 2 cm)")
    prev = np.vstack([start[None, :], poses[:-1]])
    odometry = np.empty_like(poses)
    for i, (a, b) in enumerate(zip(prev, poses, strict=True)):
        u = between(a, b)
        bias = np.array([scale_bias * u[0], scale_bias * u[1],
                         math.radians(yaw_bias_deg_per_m) * math.hypot(u[0], u[1])])
        odometry[i] = u + bias + rng.normal(0.0, odometry_sigmas(u, noise))
    echoes = (plate.signed_distance(sensors) / echo_scale
              + rng.normal(0.0, echo_sigma, len(poses)))
    outlier = rng.random(len(poses)) < outlier_rate
    echoes[outlier] = rng.uniform(*outlier_range, int(outlier.sum()))
    return SyntheticDrive(start, poses, odometry, np.abs(echoes), outlier)



def loop_drive(noise: BackendConfig, rng: np.random.Generator, *, loops: int = 4,
               offset: ArrayLike = (0.32, 0.0), **kwargs: float) -> tuple[Plate, SyntheticDrive]:
    """Counter-clockwise loops of the rotation centre around the box [0.45, 1.25] × [0.42, 0.58]
    (plate frame) of the default 1.7 × 1.0 m plate, here rotated by 10° with its corner at
    (0.3, −0.2); with a 32 cm sensor offset the sensor comes within 10–13 cm of all four
    edges. About 1.9 m and 130 measurements per loop; kwargs go to `synthetic_drive`."""
    angle, origin = math.radians(10.0), np.array([0.3, -0.2])
    plate = Plate.rectangle(1.7, 1.0, angle, origin)
    box = np.array([[0.45, 0.42], [1.25, 0.42], [1.25, 0.58], [0.45, 0.58]])
    local = np.vstack([box] * loops + [box[:1]])
    c, s = math.cos(angle), math.sin(angle)
    world = local @ np.array([[c, -s], [s, c]]).T + origin
    start = np.array([world[0, 0], world[0, 1], angle])
    return plate, synthetic_drive(plate, start, world[1:], offset, noise, rng, **kwargs)


def replay(backend: PoseBackend, drive: SyntheticDrive, initial_plate: Plate | None = None,
           initialize_after: int = 0, tags_every: int = 0) -> None:
    """Feed a drive to a backend measurement by measurement, handing over `initial_plate`
    after measurement `initialize_after` and the true pose as an external pose (AR tag) on
    every `tags_every`-th measurement (0: never)."""
    for i, (u, d) in enumerate(zip(drive.odometry, drive.echoes, strict=True)):
        tag = drive.poses[i] if tags_every and i % tags_every == 0 else None
        backend.add(u, float(d), tag)
        if initial_plate is not None and i == initialize_after:
            backend.initialize_plate(initial_plate)
