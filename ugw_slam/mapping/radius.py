"""Radius grid R (section 3.1.6): the smallest first echo whose circle covered each cell.

A frontier point on a cell with R < ρ is invalid: some measurement near it saw an edge
closer than ρ, so the sensor would come too close to the boundary there. Cells never
covered hold +inf (no evidence against them).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.grid import GridSpec, regrid


class RadiusGrid:
    """R(c) = min over measurements whose echo circle (p_t, d*_t) contains c of d*_t."""

    def __init__(self, spec: GridSpec) -> None:
        self.spec = spec
        self.values = np.full(spec.shape, np.inf)

    def reset(self) -> None:
        self.values[:] = np.inf

    def regrid(self, spec: GridSpec) -> None:
        """Move onto `spec` (a grown layout of the same lattice); new cells hold +inf."""
        self.values = regrid(self.values, self.spec, spec, np.inf)
        self.spec = spec

    def update(self, sensor_xy: ArrayLike, d_star: float) -> None:
        """Lower R to d* in the cells within d* of the sensor (section 3.1.6)."""
        p = as_points(sensor_xy, "sensor position")[0]
        d_star = float(d_star)
        if not (np.isfinite(d_star) and d_star >= 0.0):
            raise GeometryError(f"first echo distance must be finite and ≥ 0, got {d_star}")
        rows, cols, dx, dy = self.spec.window(p, d_star)
        inside = dx * dx + dy * dy <= d_star * d_star
        view = self.values[rows, cols]
        np.minimum(view, d_star, out=view, where=inside)

    def valid(self, rho: float) -> NDArray[np.bool_]:
        """Cells that pass the validity test R ≥ ρ (uncovered cells pass)."""
        return self.values >= rho

    def valid_points(self, points: ArrayLike, rho: float) -> NDArray[np.bool_]:
        """Validity test R ≥ ρ at the cells holding `points` (GeometryError off the grid)."""
        i, j = self.spec.index(points)
        return self.values[i, j] >= rho
