"""Frontier evaluation: information gain, travel distance and the utility (eqs. 3.13-3.17).

The paper's form of the utility is used (ECMR 2021): U = α(1 − d̂) + (1 − α)Î, where both
factors are min-max normalised over the candidates (eq. 3.15).

The information gain of a frontier point p_k (eq. 3.13) is the sum of the cell entropies
(eq. 3.14) over V_k, the cells whose centres lie inside the circle around p_k whose radius is
the distance from p_k to the nearest edge of the estimated plate M̂. The disk sums of all
candidates are computed at once from row-wise cumulative sums of the entropy grid: a disk is
a stack of horizontal runs, one per row, and each run is the difference of two cumulative
sums, so the cost is (candidates × disk rows) look-ups, without a loop over cells.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, as_points
from ugw_slam.mapping.grid import GridSpec, block

FloatArray = NDArray[np.float64]
_EPS = 1e-12


def cell_entropy(probability: ArrayLike) -> FloatArray:
    """Shannon entropy e(c) of each cell's probability in bits (eq. 3.14); 1 at p = 0.5."""
    p = np.clip(np.asarray(probability, dtype=float), _EPS, 1.0 - _EPS)
    return -(p * np.log2(p) + (1.0 - p) * np.log2(1.0 - p))


def gain_radius(points: ArrayLike, plate: Plate | None) -> FloatArray:
    """Radius of V_k: distance from each point to the nearest edge of M̂ (0 outside M̂).

    Without an estimate every radius is 0, so V_k is the frontier cell alone.
    """
    p = as_points(points, "frontier points")
    if plate is None:
        return np.zeros(len(p))
    return np.maximum(plate.signed_distance(p), 0.0)


def information_gain(probability: ArrayLike, spec: GridSpec, points: ArrayLike,
                     radii: ArrayLike) -> FloatArray:
    """I(p_k, M̂) = Σ_{c ∈ V_k} e(c) for every point at once (eqs. 3.13-3.14).

    V_k holds the cells whose centres lie within radii[k] of the centre of p_k's cell.
    """
    prob = np.asarray(probability, dtype=float)
    if prob.shape != spec.shape:
        raise GeometryError(f"probability: shape {prob.shape} does not match the grid "
                            f"{spec.shape}")
    pts = as_points(points, "frontier points")
    rad = np.asarray(radii, dtype=float).reshape(-1)
    if rad.shape != (len(pts),) or np.any(~np.isfinite(rad)) or np.any(rad < 0):
        raise GeometryError(f"radii: expected {len(pts)} finite values >= 0, got {rad.shape}")
    if len(pts) == 0:
        return np.zeros(0)
    ci, cj = spec.index(pts)
    r_cells = rad / spec.cell
    reach = np.ceil(r_cells).astype(np.intp)
    # only the window spanned by all disks is needed; beyond the grid the cells are unknown
    r0, r1 = int((ci - reach).min()), int((ci + reach).max()) + 1
    c0, c1 = int((cj - reach).min()), int((cj + reach).max()) + 1
    ent = cell_entropy(block(prob, (r0, r1), (c0, c1), 0.5))
    wy, wx = ent.shape
    csum = np.zeros((wy, wx + 1))
    np.cumsum(ent, axis=1, out=csum[:, 1:])
    ci, cj = ci - r0, cj - c0
    di = np.arange(-int(reach.max()), int(reach.max()) + 1)           # (R,)
    half2 = r_cells[:, None] ** 2 - di[None, :].astype(float) ** 2  # (K, R)
    rows = ci[:, None] + di[None, :]
    inside = (half2 >= -1e-9) & (rows >= 0) & (rows < wy)
    half = np.floor(np.sqrt(np.maximum(half2, 0.0)) + 1e-9).astype(np.intp)
    right = np.clip(cj[:, None] + half + 1, 0, wx)
    left = np.clip(cj[:, None] - half, 0, wx)
    rows = np.clip(rows, 0, wy - 1)
    runs = csum[rows, right] - csum[rows, left]
    return np.where(inside, runs, 0.0).sum(axis=1)


def minmax_normalise(values: ArrayLike) -> FloatArray:
    """Eq. 3.15: (f − min f)/(max f − min f); all zeros when the values are equal or single.

    With equal values the factor cannot tell the candidates apart, so it contributes the same
    (zero) amount to every utility and the other factor decides, as in step 1 of Fig. 3.10.
    """
    f = np.asarray(values, dtype=float).reshape(-1)
    if f.size == 0:
        return f
    if not np.all(np.isfinite(f)):
        raise GeometryError("utility factor: contains NaN or inf")
    lo, hi = float(f.min()), float(f.max())
    span = hi - lo
    if span <= 1e-12 * max(1.0, abs(hi)):
        return np.zeros_like(f)
    return (f - lo) / span


def utility(distance: ArrayLike, gain: ArrayLike, alpha: float) -> FloatArray:
    """U(p_k, M̂) = α(1 − d̂(p_k)) + (1 − α)Î(p_k, M̂) (eq. 3.16, the paper's form)."""
    if not (0.0 <= alpha <= 1.0):
        raise GeometryError(f"alpha: must be in [0, 1], got {alpha!r}")
    d = np.asarray(distance, dtype=float).reshape(-1)
    g = np.asarray(gain, dtype=float).reshape(-1)
    if d.shape != g.shape:
        raise GeometryError(f"utility: {d.size} distances but {g.size} gains")
    return alpha * (1.0 - minmax_normalise(d)) + (1.0 - alpha) * minmax_normalise(g)


def argmax_random_tie(values: ArrayLike, rng: np.random.Generator) -> int:
    """Eq. 3.17: index of the largest value, ties broken uniformly by the run's generator."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        raise GeometryError("argmax: no candidates")
    best = np.flatnonzero(v >= v.max() - 1e-12)
    return int(best[0]) if best.size == 1 else int(rng.choice(best))
