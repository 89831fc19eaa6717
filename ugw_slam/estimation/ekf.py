"""EKF baseline (filterpy ExtendedKalmanFilter) on the state [x, y, yaw, θ0, r0, r1, r2, r3].

Prediction (unicycle odometry): x⁻ = x ∘ u for the pose block, the plate block constant;
F = ∂(x ∘ u)/∂x with F[0, 2] = −sin(yaw)·dx − cos(yaw)·dy, F[1, 2] = cos(yaw)·dx −
sin(yaw)·dy; Q = G·diag(σ_u²)·Gᵀ with G = blockdiag(R(yaw), 1) and σ_u from
`odometry_sigmas`. filterpy's predict() is linear, so `predict_x` is overridden and F, Q are
set before every call.

Updates: each associated echo with the echo-range model h_k = r_k − (x ∘ o)·n_k
(echo_model, same as the factor graph), associated and gated as in the factor graph
(|h_k − d| ≤ echo_gate + gate_sigmas·σ(r_k)) and then by the innovation |y| ≤ gate_sigmas·√S
(an EKF has no robust cost, the gate takes its place); an external pose with H = [I₃ 0] and
a residual that wraps the yaw. Echoes before `initialize_plate` cannot update past poses;
they only decide which edges count as seen (weak prior `unseen_edge_sigma` for the others).
`poses()` returns the filtered, not smoothed, history.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike

from ugw_slam.core.config import BackendConfig, Config
from ugw_slam.core.geometry import Plate, sensor_position, wrap_angle
from ugw_slam.core.se2 import as_pose, compose
from ugw_slam.estimation.base import (
    FloatArray,
    as_external_pose,
    as_increment,
    as_offset,
    odometry_sigmas,
)
from ugw_slam.estimation.echo_model import (
    N_PLATE,
    as_echoes,
    associate,
    echo_range,
    plate_prior_sigmas,
    rectangle_params,
    rectangle_plate,
    seen_edges,
)

DIM = 3 + N_PLATE


class _UnicycleEKF(ExtendedKalmanFilter):
    """filterpy EKF whose state prediction is the SE(2) composition x ∘ u."""

    def predict_x(self, u: FloatArray) -> None:  # type: ignore[override]
        self.x[:3] = compose(self.x[:3], u)


def pose_residual(a: FloatArray, b: FloatArray) -> FloatArray:
    """a − b for (x, y, yaw) measurements with the yaw difference wrapped to [−π, π)."""
    y = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    y[2] = wrap_angle(y[2])
    return y


def _echo_jacobian(x: FloatArray, offset: FloatArray, edge: int) -> FloatArray:
    _, _, j_state, j_plate = echo_range(x[:3], x[3:], offset, edge)
    return np.concatenate([j_state, j_plate])[None, :]


def _echo_prediction(x: FloatArray, offset: FloatArray, edge: int) -> FloatArray:
    return np.array([echo_range(x[:3], x[3:], offset, edge)[0]])


_H_POSE = np.hstack([np.eye(3), np.zeros((3, N_PLATE))])


class EKFBackend:
    """Filtering SLAM: one joint Gaussian over the current pose and the rectangle."""

    name = "ekf"

    def __init__(self, config: BackendConfig, sensor_offset: ArrayLike = (0.0, 0.0),
                 initial_pose: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.config = config
        self.offset = as_offset(sensor_offset)
        self._ekf = _UnicycleEKF(dim_x=DIM, dim_z=1)
        self._ekf.x = np.zeros(DIM)
        self._ekf.x[:3] = as_pose(initial_pose, "initial_pose")
        self._ekf.P = np.eye(DIM)
        self._ekf.P[:3, :3] = np.diag([config.initial_pose_sigma, config.initial_pose_sigma,
                                       math.radians(config.initial_yaw_sigma_deg)]) ** 2
        self._external_r = np.diag([config.external_pose_sigma, config.external_pose_sigma,
                                    math.radians(config.external_yaw_sigma_deg)]) ** 2
        self._echo_r = np.array([[config.ekf_echo_range_sigma ** 2]])
        self._has_plate = False
        self._pending: list[tuple[FloatArray, float]] = []  # (sensor xy, first echo)
        self._poses: list[FloatArray] = []
        self.echoes_used = 0
        self.echoes_rejected = 0

    @classmethod
    def from_config(cls, config: Config, initial_pose: ArrayLike = (0.0, 0.0, 0.0)
                    ) -> EKFBackend:
        """Backend section for the noise, robot section for the sensor offset."""
        return cls(config.backend, (config.robot.sensor_offset_x, config.robot.sensor_offset_y),
                   initial_pose)

    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        u = as_increment(odometry_increment)
        echoes = as_echoes(echo_m)
        ext = as_external_pose(external_pose)
        self._predict(u)
        if ext is not None:
            self._ekf.update(ext, lambda x: _H_POSE, lambda x: x[:3].copy(),
                             R=self._external_r, residual=pose_residual)
            self._ekf.x[2] = wrap_angle(self._ekf.x[2])
        if self._has_plate and len(echoes):
            self._update_echoes(echoes)
        elif len(echoes):
            self._pending.append((sensor_position(self._ekf.x[:3], self.offset),
                                  float(echoes[0])))
        self._poses.append(self._ekf.x[:3].copy())

    def _predict(self, u: FloatArray) -> None:
        ekf = self._ekf
        yaw = ekf.x[2]
        c, s = math.cos(yaw), math.sin(yaw)
        f = np.eye(DIM)
        f[0, 2] = -s * u[0] - c * u[1]
        f[1, 2] = c * u[0] - s * u[1]
        g = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        q = np.zeros((DIM, DIM))
        q[:3, :3] = g @ np.diag(odometry_sigmas(u, self.config) ** 2) @ g.T
        ekf.F, ekf.Q = f, q
        ekf.predict(u)

    def _update_echoes(self, echoes: FloatArray) -> None:
        ekf = self._ekf
        cfg = self.config
        gates = cfg.echo_gate + cfg.gate_sigmas * np.sqrt(np.diag(ekf.P)[4:])
        pairs = associate(sensor_position(ekf.x[:3], self.offset), ekf.x[3:], echoes, gates,
                          cfg.further_echoes, further_gate=cfg.further_echo_gate)
        used = 0
        for edge, d in pairs:
            h = _echo_jacobian(ekf.x, self.offset, edge)
            innovation = d - _echo_prediction(ekf.x, self.offset, edge)[0]
            s = float((h @ ekf.P @ h.T)[0, 0] + self._echo_r[0, 0])
            if innovation ** 2 > cfg.gate_sigmas ** 2 * s:
                continue
            ekf.update(np.array([d]), _echo_jacobian, _echo_prediction, R=self._echo_r,
                       args=(self.offset, edge), hx_args=(self.offset, edge))
            ekf.x[2] = wrap_angle(ekf.x[2])
            used += 1
        self.echoes_used += used
        self.echoes_rejected += len(echoes) - used

    def initialize_plate(self, plate: Plate) -> None:
        """Set the plate block of the state and its covariance (prior std from the config,
        weak for unseen edges), uncorrelated with the pose. Only the first call counts."""
        if self._has_plate:
            return
        cfg = self.config
        m0 = rectangle_params(plate)
        sensors = np.array([s for s, _ in self._pending]).reshape(-1, 2)
        seen = seen_edges(sensors, [d for _, d in self._pending], m0, cfg.echo_gate,
                          cfg.seen_edge_echoes)
        self._ekf.x[3:] = m0
        self._ekf.P[3:, :] = 0.0
        self._ekf.P[:, 3:] = 0.0
        self._ekf.P[3:, 3:] = np.diag(plate_prior_sigmas(
            seen, cfg.plate_prior_theta_sigma_deg, cfg.plate_prior_sigma,
            cfg.unseen_edge_sigma)) ** 2
        self._pending = []
        self._has_plate = True

    def poses(self) -> FloatArray:
        return np.array(self._poses).reshape(-1, 3)

    def current_pose(self) -> FloatArray:
        return self._ekf.x[:3].copy()

    def plate(self) -> Plate | None:
        return rectangle_plate(self._ekf.x[3:]) if self._has_plate else None
