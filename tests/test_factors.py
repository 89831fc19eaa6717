"""Echo-range and biased odometry factors: analytic Jacobians against gtsam's numerical
derivative, residual values, shape checks."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import (
    numericalDerivative21,
    numericalDerivative22,
    numericalDerivative31,
    numericalDerivative32,
    numericalDerivative33,
)

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, line_distance, sensor_position
from ugw_slam.core.se2 import between, compose
from ugw_slam.estimation.echo_model import (
    echo_range,
    rectangle_params,
    rectangle_plate,
    sensor_edge_distances,
)
from ugw_slam.estimation.factors import (
    biased_odometry_factor,
    checked,
    echo_range_factor,
    scaled_echo_range_factor,
)
from ugw_slam.estimation.odometry_model import biased_odometry_error, correct_increment

X, L = gtsam.symbol("x", 7), gtsam.symbol("l", 0)
UNIT = gtsam.noiseModel.Isotropic.Sigma(1, 1.0)


def _values(pose: gtsam.Pose2, m: np.ndarray) -> gtsam.Values:
    v = gtsam.Values()
    v.insert(X, pose)
    v.insert(L, m)
    return v


def _random_case(rng: np.random.Generator) -> tuple[gtsam.Pose2, np.ndarray, np.ndarray, int,
                                                   float]:
    pose = gtsam.Pose2(*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi))
    m = np.concatenate([[rng.uniform(-np.pi, np.pi)], rng.uniform(-1.0, 2.0, 4)])
    return pose, m, rng.uniform(-0.5, 0.5, 2), int(rng.integers(4)), float(rng.uniform(0, 1))


@pytest.mark.parametrize("seed", range(8))
def test_echo_range_jacobians_match_numerical_derivative(seed: int) -> None:
    pose, m, offset, edge, d = _random_case(np.random.default_rng(seed))
    factor = echo_range_factor(X, L, d, edge, offset, UNIT)

    def h(p: gtsam.Pose2, mm: np.ndarray) -> np.ndarray:
        return factor.unwhitenedError(_values(p, mm))

    numeric_pose = numericalDerivative21(h, pose, m, 1e-6)
    numeric_plate = numericalDerivative22(h, pose, m, 1e-6)
    linear = factor.linearize(_values(pose, m))
    a, _ = linear.jacobian()  # σ = 1: whitened = unwhitened; columns pose (3) then plate (5)
    assert a.shape == (1, 8)
    np.testing.assert_allclose(a[:, :3], numeric_pose, atol=1e-8)
    np.testing.assert_allclose(a[:, 3:], numeric_plate, atol=1e-8)


@pytest.mark.parametrize("seed", range(8))
def test_state_jacobian_matches_finite_differences(seed: int) -> None:
    """The additive (x, y, yaw) Jacobian the EKF uses, by central differences."""
    pose, m, offset, edge, _ = _random_case(np.random.default_rng(100 + seed))
    x = np.array([pose.x(), pose.y(), pose.theta()])
    _, _, j_state, j_plate = echo_range(x, m, offset, edge)
    eps = 1e-6
    for i in range(3):
        dx = np.zeros(3)
        dx[i] = eps
        num = (echo_range(x + dx, m, offset, edge)[0] - echo_range(x - dx, m, offset, edge)[0])
        assert j_state[i] == pytest.approx(num / (2 * eps), abs=1e-8)
    for i in range(5):
        dm = np.zeros(5)
        dm[i] = eps
        num = (echo_range(x, m + dm, offset, edge)[0] - echo_range(x, m - dm, offset, edge)[0])
        assert j_plate[i] == pytest.approx(num / (2 * eps), abs=1e-8)


def test_error_is_edge_distance_of_sensor_minus_echo() -> None:
    plate = Plate.rectangle(1.7, 1.0, np.deg2rad(25.0), (0.4, -0.3))
    m = rectangle_params(plate)
    pose, offset = np.array([0.8, 0.5, 0.3]), np.array([0.32, 0.05])
    s = sensor_position(pose, offset)
    r, theta = m[1:], m[0] + 0.5 * np.pi * np.arange(4)
    expected = line_distance(s, r, theta)[0]
    np.testing.assert_allclose(sensor_edge_distances(s, m), expected, atol=1e-12)
    for edge in range(4):
        f = echo_range_factor(X, L, 0.1, edge, offset, UNIT)
        err = f.unwhitenedError(_values(gtsam.Pose2(*pose), m))
        assert err[0] == pytest.approx(expected[edge] - 0.1, abs=1e-12)
    # the nearest edge distance is the plate's signed distance (first echo of a perfect sensor)
    assert expected.min() == pytest.approx(plate.signed_distance(s)[0], abs=1e-12)


def test_rectangle_params_round_trip() -> None:
    for angle in (0.0, 10.0, 44.0, 89.5, 135.0, -30.0):
        plate = Plate.rectangle(1.7, 1.0, np.deg2rad(angle), (0.3, -0.2))
        m = rectangle_params(plate)
        assert 0.0 <= m[0] < np.pi / 2
        np.testing.assert_allclose(
            np.sort(rectangle_plate(m).corners, axis=0), np.sort(plate.corners, axis=0),
            atol=1e-12)


def test_rectangle_params_rejects_non_rectangle() -> None:
    with pytest.raises(GeometryError, match="not a rectangle"):
        rectangle_params(Plate(np.array([[0, 0], [2, 0], [1.5, 1], [0, 1.0]])))
    with pytest.raises(GeometryError, match="rectangle"):
        rectangle_params(Plate(np.array([[0, 0], [1, 0], [0, 1.0]])))


def test_wrong_jacobian_shape_raises_instead_of_crashing() -> None:
    one_d = checked(lambda v: (np.array([1.0]), [np.zeros(3)]), (3,), "bad factor")
    factor = gtsam.CustomFactor(UNIT, [X], one_d)
    values = gtsam.Values()
    values.insert(X, gtsam.Pose2())
    with pytest.raises(GeometryError, match=r"bad factor: Jacobian 0 has shape \(3,\)"):
        factor.linearize(values)
    assert factor.error(values) == pytest.approx(0.5)  # H=None path needs no Jacobian
    missing = checked(lambda v: (np.array([1.0]), []), (3,), "short factor")
    with pytest.raises(GeometryError, match="0 Jacobians for 1 keys"):
        gtsam.CustomFactor(UNIT, [X], missing).linearize(values)


def test_bad_edge_index_raises() -> None:
    with pytest.raises(GeometryError, match="edge must be 0..3"):
        echo_range_factor(X, L, 0.2, 4, (0.0, 0.0), UNIT)


X2, B = gtsam.symbol("x", 8), gtsam.symbol("b", 0)


def _odometry_values(a: gtsam.Pose2, b: gtsam.Pose2, bias: np.ndarray) -> gtsam.Values:
    v = gtsam.Values()
    v.insert(X, a)
    v.insert(X2, b)
    v.insert(B, bias)
    return v


def _numerical_jacobian3(h, a, b, c) -> np.ndarray:
    """gtsam's numerical derivatives of h(a, b, c) by each argument, side by side."""
    return np.hstack([numericalDerivative31(h, a, b, c, 1e-6),
                      numericalDerivative32(h, a, b, c, 1e-6),
                      numericalDerivative33(h, a, b, c, 1e-6)])


@pytest.mark.parametrize("seed", range(8))
def test_biased_odometry_jacobians_match_numerical_derivative(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    a = gtsam.Pose2(*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi))
    b = gtsam.Pose2(*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi))
    bias = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05)])
    factor = biased_odometry_factor(X, X2, B, rng.normal(0, 0.3, 3),
                                    gtsam.noiseModel.Isotropic.Sigma(3, 1.0))

    def h(p: gtsam.Pose2, q: gtsam.Pose2, bb: np.ndarray) -> np.ndarray:
        return factor.unwhitenedError(_odometry_values(p, q, bb))

    numeric = _numerical_jacobian3(h, a, b, bias)
    jacobian, _ = factor.linearize(_odometry_values(a, b, bias)).jacobian()
    assert jacobian.shape == (3, 8)  # columns x_{i−1} (3), x_i (3), bias (2)
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_biased_odometry_error_is_zero_for_the_biased_report() -> None:
    """û = ((1 + s)·u_t, u_ψ + ω·ℓ̂) of the true increment u gives e = 0; the corrected
    increment inverts the report."""
    a, b = np.array([0.3, -0.2, 2.9]), np.array([0.5, 0.1, -3.0])
    u = between(a, b)
    bias = np.array([0.04, np.deg2rad(3.0)])
    measured = np.array([1.04 * u[0], 1.04 * u[1], 0.0])
    measured[2] = u[2] + bias[1] * np.hypot(*measured[:2])
    e, *_ = biased_odometry_error(a, b, bias, measured)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    np.testing.assert_allclose(compose(a, correct_increment(measured, bias)), b, atol=1e-12)
    e0, *_ = biased_odometry_error(a, b, np.zeros(2), measured)  # unexplained by zero bias
    np.testing.assert_allclose(e0, [-0.04 * u[0], -0.04 * u[1], -bias[1] * 1.04 * np.hypot(
        *u[:2])], atol=1e-12)


K = gtsam.symbol("k", 0)


@pytest.mark.parametrize("seed", range(8))
def test_scaled_echo_range_jacobians_match_numerical_derivative(seed: int) -> None:
    pose, m, offset, edge, d = _random_case(np.random.default_rng(300 + seed))
    kappa = np.array([np.random.default_rng(seed).uniform(0.8, 1.2)])
    factor = scaled_echo_range_factor(X, L, K, d, edge, offset, UNIT)

    def values(p: gtsam.Pose2, mm: np.ndarray, k: np.ndarray) -> gtsam.Values:
        v = _values(p, mm)
        v.insert(K, k)
        return v

    def h(p: gtsam.Pose2, mm: np.ndarray, k: np.ndarray) -> np.ndarray:
        return factor.unwhitenedError(values(p, mm, k))

    numeric = _numerical_jacobian3(h, pose, m, kappa)
    jacobian, _ = factor.linearize(values(pose, m, kappa)).jacobian()
    assert jacobian.shape == (1, 9)  # columns pose (3), plate (5), κ (1)
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)
    # e = h/κ − d: the unscaled residual of the same echo, over κ
    plain = echo_range_factor(X, L, kappa[0] * d, edge, offset, UNIT)
    assert h(pose, m, kappa)[0] == pytest.approx(
        plain.unwhitenedError(_values(pose, m))[0] / kappa[0], abs=1e-12)


def test_scaled_echo_range_factor_rejects_a_non_positive_scale() -> None:
    factor = scaled_echo_range_factor(X, L, K, 0.2, 0, (0.0, 0.0), UNIT)
    v = _values(gtsam.Pose2(), np.array([0.0, 1.0, 1.0, 1.0, 1.0]))
    v.insert(K, np.array([0.0]))
    with pytest.raises(GeometryError, match="distance scale must be positive"):
        factor.unwhitenedError(v)
