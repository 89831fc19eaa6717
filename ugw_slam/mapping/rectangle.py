"""Rectangle estimate M̂ (eq. 3.5): the four lines maximising the filtered beamforming map.

A rectangle is four lines (r_k, θ0 + kπ/2), k = 0..3, θ0 ∈ [0, π/2), outward normals.
For a fixed θ0 the objective Σ_k L̂(r_k, θ0 + kπ/2) separates into four independent 1-D
maximisations over r, one per side, so the exact grid maximiser is: for every θ row, the
best admissible r; then, for every θ0, the sum of the four rows θ0 + kπ/2; then the best θ0.

Admissible means r ≥ lower(θ): every sensor position (and, with the mask F of eq. 3.11,
every known in-plate cell) lies on the plate side x·n ≤ r. Below the grid resolution the
estimate is refined with a parabola through the θ0 scores and, per side, a parabola in r
and a linear interpolation of r between the two θ rows bracketing the refined θ0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.beamforming import BeamformingMap

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RectangleEstimate:
    """Estimated plate M̂: side k has outward normal θ0 + kπ/2 and offset r[k] (world frame).

    `score` is the maximised objective of eq. 3.5 divided by the number of measurements, and
    `votes[k]` side k's share of it, L̂(r_k, θ_k) per measurement: a side no echo put there
    (it only bounds the known region) has a vote near the noise floor.
    """

    plate: Plate
    score: float
    theta0: float
    r: FloatArray
    votes: FloatArray = field(default_factory=lambda: np.zeros(4))

    @property
    def theta(self) -> FloatArray:
        return self.theta0 + np.arange(4) * (np.pi / 2)


def _parabola_offset(left: float, mid: float, right: float) -> float:
    """Vertex offset in [−0.5, 0.5] of the parabola through (−1, l), (0, m), (1, r)."""
    den = left - 2.0 * mid + right
    if not (np.isfinite(left) and np.isfinite(right)) or den >= 0.0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / den, -0.5, 0.5))


def estimate_rectangle(bmap: BeamformingMap, lower: FloatArray | None = None,
                       q_steps: NDArray[np.intp] | None = None) -> RectangleEstimate | None:
    """Exact grid maximiser of eq. 3.5 over θ0 ∈ [0, π/2) with sub-grid refinement.

    `lower` (n_theta,) is the smallest admissible world-frame r per θ row: the support
    function of the sensor positions and, with the mask F of eq. 3.11, of the known
    in-plate cells. `q_steps` (m, n_theta) are the map columns from which each level of the
    soft mask Q̂ lies behind the line (see `masks.q_steps`); Q̂ = (#levels passed)/m
    multiplies the map (eq. 4.5). Returns None when no measurement has been added or no
    row has an admissible line.

    Since the sensor support is part of `lower`, L is zero beyond lower + max_range, so only
    a window of n_env columns per row is searched; a piecewise-constant Q̂ is handled by
    segment maxima (np.maximum.reduceat) instead of a full product.
    """
    if bmap.count == 0:
        return None
    n_theta, n_rho = bmap.values.shape
    rows = np.arange(n_theta)
    if lower is None:
        lo, width = np.zeros(n_theta, np.intp), n_rho
    else:
        lo, width = bmap.rho_index(lower), min(bmap.n_env + 1, n_rho)
    win = sliding_window_view(bmap.store, width + 1, axis=1)[rows, lo]  # (n_theta, width + 1)
    if int(lo.max()) + width >= n_rho:  # lines outside the mapped region
        win[lo[:, None] + np.arange(width + 1)[None, :] >= n_rho] = -np.inf
    win[:, width] = -np.inf  # sentinel column closing every row's last segment
    if q_steps is None:
        bounds = np.zeros((n_theta, 1), np.intp)
        weights = np.ones(1)
    else:
        bounds = np.clip(np.asarray(q_steps).T - lo[:, None], 0, width)
        weights = np.arange(1, bounds.shape[1] + 1) / bounds.shape[1]
    edges = np.concatenate([bounds, np.full((n_theta, 1), width)], axis=1)
    flat = (rows[:, None] * (width + 1) + edges).ravel()
    segmax = np.maximum.reduceat(win.ravel(), flat).reshape(n_theta, -1)[:, :-1]
    segmax = np.where(edges[:, 1:] > edges[:, :-1], segmax, -np.inf) * weights
    rowmax = segmax.max(axis=1).astype(float)

    q = n_theta // 4
    score = rowmax.reshape(4, q).sum(axis=0)  # score[k0] = Σ_k rowmax[k0 + k·q]
    k0 = int(np.argmax(score))
    if not np.isfinite(score[k0]):
        return None
    dtheta = 2.0 * np.pi / n_theta
    delta = _parabola_offset(score[(k0 - 1) % q], score[k0], score[(k0 + 1) % q])
    step = 1 if delta >= 0 else -1
    offset = bmap.offset
    ar = np.arange(width)

    def refined_r(row: int) -> float:
        level = np.searchsorted(bounds[row], ar, side="right")  # levels passed at column j
        vals = win[row, :width] * (level / len(weights))
        i = int(np.argmax(vals))
        left = vals[i - 1] if i >= 1 else -np.inf
        right = vals[i + 1] if i + 1 < width else -np.inf
        off = _parabola_offset(float(left), float(vals[i]), float(right))
        return float(offset[row] + bmap.rho[0] + (lo[row] + i + off) * bmap.r_step)

    r = np.empty(4)
    votes = np.array([rowmax[k0 + k * q] for k in range(4)]) / bmap.count
    for k in range(4):
        row = k0 + k * q
        r0 = refined_r(row)
        nb = (row + step) % n_theta
        r1 = refined_r(nb) if np.isfinite(rowmax[nb]) else r0
        r[k] = r0 + abs(delta) * (r1 - r0) if abs(r1 - r0) <= 4 * bmap.r_step else r0
    theta0 = (k0 + delta) * dtheta
    if theta0 < 0.0:
        theta0, r, votes = theta0 + np.pi / 2, np.roll(r, -1), np.roll(votes, -1)
    elif theta0 >= np.pi / 2:
        theta0, r, votes = theta0 - np.pi / 2, np.roll(r, 1), np.roll(votes, 1)
    for k in range(2):  # degenerate width (flat map): open the pair by one r step
        if r[k] + r[k + 2] <= 1e-9:
            r[k] += bmap.r_step
            r[k + 2] += bmap.r_step
    thetas = theta0 + np.arange(4) * (np.pi / 2)
    plate = Plate.from_lines(r, thetas)
    return RectangleEstimate(plate=plate, score=float(score[k0]) / bmap.count,
                             theta0=float(theta0), r=r, votes=votes)


def rectangle_errors(estimate: RectangleEstimate, plate: Plate) -> tuple[float, float]:
    """(largest corner distance [m], orientation error [deg, modulo 90°]) against a true
    rectangular plate, corners matched by the best cyclic shift."""
    c_est, c_true = estimate.plate.corners, plate.corners
    if len(c_est) != len(c_true):
        return float("inf"), float("inf")
    err = min(float(np.hypot(*(np.roll(c_est, k, axis=0) - c_true).T).max())
              for k in range(len(c_true)))
    true0 = float(np.mod(plate.lines[1][0], np.pi / 2))
    d = np.mod(estimate.theta0 - true0 + np.pi / 4, np.pi / 2) - np.pi / 4
    return err, float(np.rad2deg(abs(d)))
