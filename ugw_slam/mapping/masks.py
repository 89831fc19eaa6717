"""Masks that filter the beamforming map: F (eq. 3.11) and the soft mask Q̂ (eqs. 4.3-4.5).

With outward normals, a line (r, θ) can be a plate edge only if every point known to be on
the plate lies on its plate side, x·n(θ) ≤ r. For a set S that is r ≥ h_S(θ), where
h_S(θ) = max_{x∈S} x·n(θ) is the support function of S (`region_support`).

F (eq. 3.11): F(r, θ) = 1 if r ≥ h_G(θ), 0 otherwise, G the cells labelled in-plate.

Q̂ (eqs. 4.3-4.5, soft): Q(r, θ) = 0 when some in-plate point lies beyond the line. With a
soft grid Ô ∈ [0, 1] (0 in-plate), let S_t = {x: Ô(x) < t}; a line with r < h_{S_t}(θ) has
a cell of value below t beyond it. Q̂ is the share of levels t_1 < … < t_m whose set
lies behind the line, Q̂(r, θ) = (1/m)·Σ_j [r ≥ h_{S_tj}(θ)]: 0 if a confidently in-plate
cell lies beyond, 1 if only unknown/outside cells do, and graded in between.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]

#: levels t_j of the soft mask Q̂ (ch. 4 grid values; 0.3 is its in-plate threshold)
Q_LEVELS = (0.1, 0.2, 0.3, 0.4)


def support_function(points: ArrayLike, normals: FloatArray) -> FloatArray:
    """h(θ) = max_i p_i·n(θ) for normals (n_theta, 2); −inf for an empty set."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return np.full(len(normals), -np.inf)
    p = as_points(p, "support points")
    return (normals @ p.T).max(axis=1)


def region_extremes(region: NDArray[np.bool_], spec: GridSpec) -> FloatArray:
    """Centres of the leftmost and rightmost True cell of every grid row, (M, 2)."""
    rows = np.flatnonzero(region.any(axis=1))
    if rows.size == 0:
        return np.empty((0, 2))
    sub = region[rows]
    nx = region.shape[1]
    left = np.argmax(sub, axis=1)
    right = nx - 1 - np.argmax(sub[:, ::-1], axis=1)
    y = spec.origin[1] + (rows + 0.5) * spec.cell
    xs = spec.origin[0] + (np.concatenate([left, right]) + 0.5) * spec.cell
    return np.stack([xs, np.concatenate([y, y])], axis=1)


def hull_vertices(points: FloatArray) -> FloatArray:
    """The vertices of the convex hull of `points` (M, 2), which have the same support
    function; all points when there are at most three or they are collinear."""
    if len(points) < 4:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points


def region_support(region: NDArray[np.bool_], spec: GridSpec,
                   normals: FloatArray) -> FloatArray:
    """Support function of the cell centres where `region` is True (eq. 3.11's bound),
    evaluated on the hull vertices of the row extremes only: h_S equals the support function
    of the convex hull of S, so only the leftmost and rightmost cell of every grid row are
    needed (every cell lies on a horizontal segment between those two), and of those only
    the vertices of their convex hull."""
    return support_function(hull_vertices(region_extremes(region, spec)), normals)


def mask_f(bmap: BeamformingMap, lower: FloatArray) -> NDArray[np.bool_]:
    """F(r, θ) of eq. 3.11 on the map grid: True where r ≥ lower(θ)."""
    return bmap.line_r() >= lower[:, None]


def q_steps(regions: Sequence[NDArray[np.bool_]], spec: GridSpec,
            bmap: BeamformingMap) -> NDArray[np.intp]:
    """(m, n_theta) map columns from which each sub-level set S_tj = {Ô < t_j} (one boolean
    (ny, nx) array per level, e.g. for `Q_LEVELS`) lies behind the line: r ≥ h_{S_tj}(θ)."""
    return np.stack([bmap.rho_index(region_support(region, spec, bmap.normals))
                     for region in regions])


def soft_mask_q(steps: NDArray[np.intp], bmap: BeamformingMap) -> NDArray[np.float32]:
    """Soft mask Q̂(r, θ) = (1/m)·Σ_j [r ≥ h_{S_tj}(θ)] ∈ [0, 1] on the map grid
    (eqs. 4.3-4.5), from `q_steps`."""
    n_rho = bmap.rho.size
    cols = np.arange(n_rho)
    q = np.zeros((bmap.n_theta, n_rho), np.float32)
    for idx in steps:
        q += cols[None, :] >= idx[:, None]
    return q / np.float32(len(steps))


def filtered_map(bmap: BeamformingMap, lower: FloatArray | None = None,
                 weight: NDArray[np.floating] | None = None) -> NDArray[np.float32]:
    """L̂ = F·L (eq. 3.12) or Q̂·L (eq. 4.5), with lines below `lower` set to 0."""
    values = bmap.values if weight is None else bmap.values * weight
    if lower is None:
        return np.array(values, dtype=np.float32)
    return np.where(mask_f(bmap, lower), values, 0.0).astype(np.float32)
