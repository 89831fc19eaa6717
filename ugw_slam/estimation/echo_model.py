"""The echo-range measurement model shared by every estimating backend (pure numpy).

The plate is one rectangle landmark with parameters m = (θ0, r0, r1, r2, r3): edge k is the
line (r_k, θ0 + kπ/2) with outward normal n_k (docs/dataset-format.md, the rectangle model of
eq. 3.5). The first echo d* of a sensor at s is the distance to the nearest edge, so the
predicted echo for an associated edge k is (eq. 3.3 with outward normals)

    h_k(x, m) = r_k − s(x)·n_k,   s(x) = pose ∘ offset = t + R(yaw)·o.

Jacobians are given both for the additive state (x, y, yaw) used by the EKF and for gtsam's
Pose2 tangent ξ = (v_x, v_y, ω) with the right-perturbation retract x ⊕ ξ = x ∘ Exp(ξ)
(first order: t' = t + R·v, yaw' = yaw + ω), used by the factor graph.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, wrap_angle

FloatArray = NDArray[np.float64]

N_PLATE = 5  # θ0, r0..r3
HALF_PI = 0.5 * math.pi


def rectangle_params(plate: Plate, tol: float = 1e-6) -> FloatArray:
    """(θ0, r0..r3) of a rectangular plate, θ0 ∈ [0, π/2), edge k normal θ0 + kπ/2."""
    r, theta = plate.lines
    if len(r) != 4:
        raise GeometryError(f"plate: expected a rectangle (4 corners), got {len(r)} corners")
    order = np.argsort(theta)  # θ ∈ [0, 2π): the smallest normal lies in [0, π/2)
    r, theta = r[order], theta[order]
    expected = theta[0] + HALF_PI * np.arange(4)
    if np.max(np.abs(wrap_angle(theta - expected))) > tol:
        raise GeometryError("plate: edges are not perpendicular, not a rectangle")
    return np.concatenate([[theta[0]], r])


def rectangle_plate(params: ArrayLike) -> Plate:
    """Plate bounded by the four lines (r_k, θ0 + kπ/2) of params (θ0, r0..r3)."""
    m = np.asarray(params, dtype=float)
    if m.shape != (N_PLATE,) or not np.all(np.isfinite(m)):
        raise GeometryError(f"plate parameters: expected finite (θ0, r0..r3), got {m.tolist()}")
    return Plate.from_lines(m[1:], m[0] + HALF_PI * np.arange(4))


def sensor_edge_distances(sensor_xy: ArrayLike, params: ArrayLike) -> FloatArray:
    """(4,) distances r_k − s·n_k from a sensor position to the four edges (positive inside)."""
    sx, sy = np.asarray(sensor_xy, dtype=float)
    m = np.asarray(params, dtype=float)
    th = m[0] + HALF_PI * np.arange(4)
    return m[1:] - (sx * np.cos(th) + sy * np.sin(th))


def echo_range(pose: ArrayLike, params: ArrayLike, offset: ArrayLike,
               edge: int) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """h_k = r_k − s·n_k (eq. 3.3) and its Jacobians.

    Returns (h, dh/dξ Pose2 tangent (3,), dh/d(x, y, yaw) (3,), dh/dm (5,)).
    """
    x, y, yaw = pose
    ox, oy = offset
    c, s = math.cos(yaw), math.sin(yaw)
    sx, sy = x + c * ox - s * oy, y + s * ox + c * oy
    th = params[0] + edge * HALF_PI
    nx, ny = math.cos(th), math.sin(th)
    h = params[1 + edge] - (sx * nx + sy * ny)
    # ∂s/∂yaw = R·(−o_y, o_x), identical to ∂s/∂ω of the right perturbation
    d_yaw = -(nx * (-s * ox - c * oy) + ny * (c * ox - s * oy))
    j_state = np.array([-nx, -ny, d_yaw])
    j_tangent = np.array([-(c * nx + s * ny), -(-s * nx + c * ny), d_yaw])
    j_plate = np.zeros(N_PLATE)
    j_plate[0] = sx * math.sin(th) - sy * math.cos(th)
    j_plate[1 + edge] = 1.0
    return h, j_tangent, j_state, j_plate


def as_echoes(echo_m: float | ArrayLike | None) -> FloatArray:
    """Echo distances of one measurement as a (K,) array: None → empty, float → (1,)."""
    if echo_m is None:
        return np.zeros(0)
    e = np.atleast_1d(np.asarray(echo_m, dtype=float))
    if e.ndim != 1 or not np.all(np.isfinite(e)) or np.any(e < 0.0):
        raise GeometryError(f"echo_m: expected None or non-negative finite distances [m], "
                            f"got {np.asarray(echo_m).tolist()}")
    return e


def associate(sensor_xy: ArrayLike, params: ArrayLike, echoes: FloatArray,
              gates: float | ArrayLike, further: bool,
              missed_gate: float | None = None,
              further_gate: float | None = None) -> list[tuple[int, float]]:
    """Data association: the first echo to the nearest edge under the estimate, further
    echoes to the edge whose predicted distance is closest; a pair (k, d) is kept only if
    |h_k − d| ≤ gates[k] (one gate per edge, or one for all), for a further echo also
    ≤ `further_gate` (a second-order ghost lies farther than the second edge, but within a
    wide gate of some edge). With `missed_gate`, a first
    echo longer than the nearest edge's prediction by more than that goes to the edge that
    predicts it best, if that one is within missed_gate: the detector missed the nearest
    echo (e.g. two edges equally far), so the echo must not drag a weakly known nearest edge
    (a wide gate) out onto another edge's distance. Returns [(edge, d), ...]."""
    if len(echoes) == 0:
        return []
    h = sensor_edge_distances(sensor_xy, params)
    g = np.broadcast_to(np.asarray(gates, dtype=float), (4,))
    pairs: list[tuple[int, float]] = []
    k = int(np.argmin(h))
    if missed_gate is not None and echoes[0] - h[k] > missed_gate:
        best = int(np.argmin(np.abs(h - echoes[0])))
        if abs(h[best] - echoes[0]) <= missed_gate:
            k = best
    if abs(h[k] - echoes[0]) <= g[k]:
        pairs.append((k, float(echoes[0])))
    if further:
        cap = np.inf if further_gate is None else further_gate
        for d in echoes[1:]:
            k = int(np.argmin(np.abs(h - d)))
            if abs(h[k] - d) <= min(g[k], cap) and all(k != e for e, _ in pairs):
                pairs.append((k, float(d)))
    return pairs


def seen_edges(sensor_xy: ArrayLike, first_echoes: ArrayLike, params: ArrayLike, gate: float,
               min_count: int) -> NDArray[np.bool_]:
    """(4,) True for edges that at least `min_count` stored first echoes associate with (as in
    `associate`); the others get a weak prior when the landmark is initialised."""
    counts = np.zeros(4, dtype=int)
    for s, d in zip(np.reshape(sensor_xy, (-1, 2)), np.asarray(first_echoes, dtype=float),
                    strict=True):
        for k, _ in associate(s, params, np.array([d]), gate, False):
            counts[k] += 1
    return counts >= min_count


def plate_prior_sigmas(seen: ArrayLike, theta_sigma_deg: float, seen_sigma: float,
                       unseen_sigma: float) -> FloatArray:
    """Prior std of (θ0, r0..r3) of the initial landmark: weak for unseen edges."""
    r = np.where(np.asarray(seen, dtype=bool), seen_sigma, unseen_sigma)
    return np.concatenate([[math.radians(theta_sigma_deg)], r])
