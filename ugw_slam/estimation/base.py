"""The pose-backend role: measurements in, pose estimates x_1..t and a plate estimate out.

The exploration loop calls, once per measurement,

    backend.add(odometry_increment, echo_m, external_pose=None)

with the odometry increment (dx, dy, dyaw) in the robot frame of the previous measurement
pose (the first call: relative to the start pose given to the constructor), the detected
echo distance(s) of the sensor at pose ∘ offset (None, one float — the first echo d* — or a
sequence with the first echo first) and an optional external pose (tracker / AR tag, world
frame). It then reads `poses()` (one row per `add`), `current_pose()` and `plate()`, and
hands over the beamforming rectangle once it is stable with `initialize_plate(plate)`.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import BackendConfig
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.core.se2 import as_pose
from ugw_slam.evaluation.trajectory import max_corner_error
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]


@runtime_checkable
class PoseBackend(Protocol):
    """Pose estimator; every variant keeps x_1..t and (once initialised) a plate estimate."""

    name: str

    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        """Process one measurement (odometry since the previous one, echoes, optional pose)."""
        ...

    def poses(self) -> FloatArray:
        """(N, 3) current estimates (x, y, yaw) of every measurement pose, world frame."""
        ...

    def current_pose(self) -> FloatArray:
        """(3,) estimate of the latest pose (the start pose before the first `add`)."""
        ...

    def plate(self) -> Plate | None:
        """Current plate estimate, None before `initialize_plate`."""
        ...

    def initialize_plate(self, plate: Plate) -> None:
        """Seed the plate landmark from a rectangle estimate (e.g. the beamforming map)."""
        ...


@runtime_checkable
class EchoScaleBackend(PoseBackend, Protocol):
    """A pose backend that also estimates the echoes' distance scale κ (true distance = κ ·
    the stated model's)."""

    def echo_scale(self) -> tuple[float, float] | None:
        """(κ̂, its std), or None when not modelled or before the first measurement."""
        ...

    def initialize_plate(self, plate: Plate, echo_scale: float | None = None) -> None:
        """Seed the landmark from a rectangle estimated with the echoes times `echo_scale`."""
        ...


def as_increment(increment: ArrayLike) -> FloatArray:
    """Validate an odometry increment (dx, dy, dyaw) in the robot frame."""
    return as_pose(increment, "odometry_increment")


def as_external_pose(pose: ArrayLike | None) -> FloatArray | None:
    """None, a NaN row (tracker lost the tag) → None; otherwise a validated (3,) pose."""
    if pose is None:
        return None
    p = np.asarray(pose, dtype=float)
    if p.shape == (3,) and np.all(np.isnan(p)):
        return None
    return as_pose(p, "external_pose")


def as_offset(offset: ArrayLike) -> FloatArray:
    o = np.asarray(offset, dtype=float)
    if o.shape != (2,) or not np.all(np.isfinite(o)):
        raise GeometryError(f"sensor_offset: expected finite (x, y) [m], got {o.tolist()}")
    return o


def odometry_sigmas(increment: FloatArray, cfg: BackendConfig) -> FloatArray:
    """Std of (dx, dy, dyaw) of one increment of length ℓ = |(dx, dy)|: translation
    `odometry_translation_noise`·ℓ, yaw `odometry_rotation_noise_deg_per_m`·ℓ +
    `odometry_turn_noise`·|dyaw|, each at least its floor (in-place turns, standstill)."""
    length = math.hypot(increment[0], increment[1])
    sigma_t = max(cfg.odometry_translation_noise * length, cfg.odometry_min_sigma)
    sigma_r = max(math.radians(cfg.odometry_rotation_noise_deg_per_m) * length
                  + cfg.odometry_turn_noise * abs(increment[2]),
                  math.radians(cfg.odometry_min_yaw_sigma_deg))
    return np.array([sigma_t, sigma_t, sigma_r])


def heard_echoes(obs: EchoObservation | None, further: bool) -> list[float] | None:
    """What a backend hears of one measurement: the first echo (None without one) and, with
    `further` (backend.further_echoes), the next one, mostly the second edge (the later ones
    are mostly second-order ghosts; see docs/decisions.md)."""
    if obs is None or obs.first_echo is None:
        return None
    if further and obs.further_echoes:
        return [obs.first_echo, obs.further_echoes[0]]
    return [obs.first_echo]


def sensor_positions(backend: PoseBackend, offset: ArrayLike) -> FloatArray:
    """(N, 2) sensor positions pose ∘ offset of every estimated pose (for map rebuilds)."""
    p = backend.poses()
    return sensor_position(p, as_offset(offset)) if len(p) else np.zeros((0, 2))


class PlateStability:
    """Decides when the beamforming rectangle is stable enough to seed the landmark: after
    `count` consecutive estimates whose matched corners moved by at most `tolerance` [m]
    (config: backend.plate_stable_tolerance, backend.plate_stable_count)."""

    def __init__(self, tolerance: float, count: int) -> None:
        if not (tolerance > 0 and count >= 1):
            raise GeometryError(f"plate stability: need tolerance > 0 and count ≥ 1, got "
                                f"{tolerance}, {count}")
        self.tolerance, self.count = tolerance, count
        self._last: Plate | None = None
        self._streak = 0

    @classmethod
    def from_config(cls, cfg: BackendConfig) -> PlateStability:
        return cls(cfg.plate_stable_tolerance, cfg.plate_stable_count)

    def update(self, plate: Plate | None) -> bool:
        """Feed the latest estimate (None: none yet); True once it has been stable."""
        if plate is None:
            self._last, self._streak = None, 0
            return False
        last, self._last = self._last, plate
        if last is not None and len(last.corners) == len(plate.corners):
            stable = max_corner_error(plate, last) <= self.tolerance
            self._streak = self._streak + 1 if stable else 0
        return self._streak >= self.count
