"""gtsam factors of the factor-graph backend: the echo-range factor, with or without the
echoes' distance scale, and the biased odometry factor (the only custom ones).

Echo-range factor between a pose x_i (Pose2) and the rectangle landmark m = (θ0, r0..r3)
(Vector5, see echo_model): residual e = h_k(x_i, m) − d = r_k − (x_i ∘ o)·n_k − d for the
associated edge k and measured echo d, with the analytic Jacobians of echo_model.echo_range
(Pose2 tangent: gtsam's retract x ∘ Exp(ξ), ξ = (v_x, v_y, ω)). The rectangle landmark keeps
the four edges perpendicular by construction, so no perpendicularity factors are needed.

Scaled echo-range factor, the same on (x_i, m, κ) with κ (Vector1) the echoes' distance
scale (true distance = κ · the distance the stated propagation model gives): e = h_k/κ − d,
in the measured distance's units, so that its noise does not shrink with the map (with
e = h_k − κ·d a map scaled by α < 1 would explain every echo error α times better);
∂e/∂κ = −h_k/κ², the other Jacobians those of h_k over κ.

Biased odometry factor between x_{i−1}, x_i (Pose2) and the run's odometry bias β = (s, ω)
(Vector2): residual ĥ(x_{i−1}, x_i, β) − û of odometry_model (scale and heading drift).

Every error function is wrapped by `checked`, which validates e and the Jacobians.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gtsam
import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.core.errors import GeometryError
from ugw_slam.estimation.echo_model import N_PLATE, echo_range
from ugw_slam.estimation.odometry_model import N_BIAS, biased_odometry_error

FactorResult = tuple[np.ndarray, list[np.ndarray]]
ErrorFunction = Callable[[gtsam.CustomFactor, gtsam.Values, gtsam.JacobianVector | None],
                         np.ndarray]


def checked(evaluate: Callable[[gtsam.Values], FactorResult], tangent_dims: Sequence[int],
            name: str) -> ErrorFunction:
    """CustomFactor error function f(this, values, H) around `evaluate(values) → (e, [J_i])`
    that checks e is (m,) finite and each J_i is (m × tangent dim of key i) before gtsam
    sees them: gtsam reads the Jacobians a Python factor writes without checking them, and a
    wrong shape crashes the interpreter."""
    dims = tuple(tangent_dims)

    def error(this: gtsam.CustomFactor, values: gtsam.Values,
              H: gtsam.JacobianVector | None) -> np.ndarray:
        e, jacobians = evaluate(values)
        m = e.shape[0] if e.ndim == 1 else -1
        if m < 1 or not np.all(np.isfinite(e)):
            raise GeometryError(f"{name}: error must be a finite 1-D vector, got {e!r}")
        if H is not None:
            if len(jacobians) != len(dims):
                raise GeometryError(f"{name}: {len(jacobians)} Jacobians for {len(dims)} keys")
            for i, (j, d) in enumerate(zip(jacobians, dims, strict=True)):
                if j.shape != (m, d) or not np.all(np.isfinite(j)):
                    raise GeometryError(f"{name}: Jacobian {i} has shape {j.shape}, "
                                        f"expected ({m}, {d}) and finite")
                H[i] = j
        return e

    return error


def echo_range_evaluator(pose_key: int, plate_key: int, echo_m: float, edge: int,
                         offset: ArrayLike) -> Callable[[gtsam.Values], FactorResult]:
    """values → (e = h_k − d (1,), [∂e/∂ξ (1×3), ∂e/∂m (1×5)])."""
    if edge not in (0, 1, 2, 3):
        raise GeometryError(f"echo-range factor: edge must be 0..3, got {edge}")
    o = (float(offset[0]), float(offset[1]))
    d = float(echo_m)

    def evaluate(values: gtsam.Values) -> FactorResult:
        pose = values.atPose2(pose_key)
        m = values.atVector(plate_key)
        h, j_pose, _, j_plate = echo_range((pose.x(), pose.y(), pose.theta()), m, o, edge)
        return np.array([h - d]), [j_pose.reshape(1, 3), j_plate.reshape(1, N_PLATE)]

    return evaluate


def echo_range_factor(pose_key: int, plate_key: int, echo_m: float, edge: int,
                      offset: ArrayLike, noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """The echo-range factor e = r_k − (x ∘ o)·n_k − d on (Pose2, Vector5 rectangle)."""
    evaluate = echo_range_evaluator(pose_key, plate_key, echo_m, edge, offset)
    return gtsam.CustomFactor(noise, [pose_key, plate_key],
                              checked(evaluate, (3, N_PLATE), "echo-range factor"))


def scaled_echo_range_factor(pose_key: int, plate_key: int, scale_key: int, echo_m: float,
                             edge: int, offset: ArrayLike,
                             noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """The echo-range factor with the distance scale κ: e = (r_k − (x ∘ o)·n_k)/κ − d on
    (Pose2, Vector5 rectangle, Vector1 κ)."""
    unscaled = echo_range_evaluator(pose_key, plate_key, 0.0, edge, offset)
    d = float(echo_m)

    def evaluate(values: gtsam.Values) -> FactorResult:
        (h,), (j_pose, j_plate) = unscaled(values)
        kappa = float(values.atVector(scale_key)[0])
        if not kappa > 0.0:
            raise GeometryError(f"scaled echo-range factor: distance scale must be positive, "
                                f"got {kappa}")
        return (np.array([h / kappa - d]),
                [j_pose / kappa, j_plate / kappa, np.array([[-h / kappa**2]])])

    return gtsam.CustomFactor(noise, [pose_key, plate_key, scale_key],
                              checked(evaluate, (3, N_PLATE, 1), "scaled echo-range factor"))


def biased_odometry_factor(from_key: int, to_key: int, bias_key: int, measured: ArrayLike,
                           noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """The odometry factor e = ĥ(x_{i−1}, x_i, β) − û on (Pose2, Pose2, Vector2 bias)."""
    u = np.asarray(measured, dtype=float).copy()

    def evaluate(values: gtsam.Values) -> FactorResult:
        a, b = values.atPose2(from_key), values.atPose2(to_key)
        e, j_from, j_to, j_bias = biased_odometry_error(
            (a.x(), a.y(), a.theta()), (b.x(), b.y(), b.theta()), values.atVector(bias_key), u)
        return e, [j_from, j_to, j_bias]

    return gtsam.CustomFactor(noise, [from_key, to_key, bias_key],
                              checked(evaluate, (3, 3, N_BIAS), "odometry factor"))
