"""Wheel odometry with a per-run systematic error (pure numpy; the factor graph's motion model).

The error is modelled as a scale error s of the travelled distance (wheel radius) and a
heading drift ω per metre (track width, a constant slip), plus a small random part. For the
robot-frame increment u = x_{i−1}⁻¹ ∘ x_i = (u_x, u_y, u_ψ) between two poses and the bias
β = (s, ω), the predicted report is

    ĥ(x_{i−1}, x_i, β) = ((1 + s)·u_x, (1 + s)·u_y, u_ψ + ω·ℓ̂),

ℓ̂ = |(û_x, û_y)| the reported length (a constant of the factor, so the model is linear in
ω). The residual is e = ĥ − û with the yaw part wrapped. Why a bias variable rather than
per-step noise: docs/decisions.md.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.core.geometry import wrap_angle
from ugw_slam.core.se2 import between
from ugw_slam.estimation.echo_model import FloatArray

N_BIAS = 2  # scale s [-], heading drift ω [rad/m]


def biased_odometry_error(pose_from: ArrayLike, pose_to: ArrayLike, bias: ArrayLike,
                          measured: ArrayLike
                          ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """e = ĥ(x_{i−1}, x_i, β) − û (module docstring) and its Jacobians.

    Returns (e (3,), ∂e/∂ξ_{i−1} (3×3), ∂e/∂ξ_i (3×3), ∂e/∂β (3×2)). The Jacobians are for
    gtsam's Pose2 tangent (right perturbation x ∘ Exp(ξ), ξ = (v_x, v_y, ω)) and the additive
    bias: ∂u_t/∂v_{i−1} = −I, ∂u_t/∂ω_{i−1} = (u_y, −u_x), ∂u_ψ/∂ω_{i−1} = −1,
    ∂u_t/∂v_i = R(u_ψ), ∂u_ψ/∂ω_i = 1.
    """
    u = between(pose_from, pose_to)
    s, omega = float(bias[0]), float(bias[1])
    mx, my, mpsi = (float(v) for v in measured)
    length = math.hypot(mx, my)
    k = 1.0 + s
    e = np.array([k * u[0] - mx, k * u[1] - my, float(wrap_angle(u[2] + omega * length - mpsi))])
    c, sn = math.cos(u[2]), math.sin(u[2])
    j_from = np.array([[-k, 0.0, k * u[1]],
                       [0.0, -k, -k * u[0]],
                       [0.0, 0.0, -1.0]])
    j_to = np.array([[k * c, -k * sn, 0.0],
                     [k * sn, k * c, 0.0],
                     [0.0, 0.0, 1.0]])
    j_bias = np.array([[u[0], 0.0], [u[1], 0.0], [0.0, length]])
    return e, j_from, j_to, j_bias


def correct_increment(measured: ArrayLike, bias: ArrayLike) -> FloatArray:
    """The increment û with the bias β removed (the initial guess of the next pose)."""
    mx, my, mpsi = (float(v) for v in measured)
    k = 1.0 + float(bias[0])
    return np.array([mx / k, my / k, float(wrap_angle(mpsi - float(bias[1]) * math.hypot(mx, my)))])
