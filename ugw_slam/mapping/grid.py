"""Regular grid layout shared by the occupancy, in-plate and radius grids, and its growth.

The maps grow as the echoes reveal the plate: `GridSpec.grown` extends a layout to cover a
box, in whole cells on the same lattice, and `regrid` carries an array over to another
layout of that lattice (the overlap copied, the rest filled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import as_points


@dataclass(frozen=True)
class GridSpec:
    """An (ny, nx) grid of square cells; cell (i, j) has its centre at
    origin + ((j + 0.5)·cell, (i + 0.5)·cell), so row i runs along y and column j along x."""

    origin: tuple[float, float]
    cell: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.cell) and self.cell > 0):
            raise GeometryError(f"grid cell size must be positive, got {self.cell}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise GeometryError(f"grid shape must be two positive ints, got {self.shape}")
        if not np.all(np.isfinite(self.origin)):
            raise GeometryError(f"grid origin must be finite, got {self.origin}")

    @classmethod
    def around(cls, center: ArrayLike, half_extent: float, cell: float) -> GridSpec:
        """Square grid of side 2·half_extent centred on `center` (e.g. the start position)."""
        c = as_points(center, "grid centre")[0]
        n = int(np.ceil(2.0 * half_extent / cell))
        return cls((float(c[0] - n * cell / 2), float(c[1] - n * cell / 2)), float(cell), (n, n))

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], cell: float,
                 margin: float = 0.0) -> GridSpec:
        """Grid covering (xmin, ymin, xmax, ymax) plus a margin on every side."""
        x0, y0, x1, y1 = bounds
        nx = int(np.ceil((x1 - x0 + 2 * margin) / cell))
        ny = int(np.ceil((y1 - y0 + 2 * margin) / cell))
        return cls((x0 - margin, y0 - margin), float(cell), (ny, nx))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) for matplotlib's imshow(origin='lower')."""
        ny, nx = self.shape
        return (self.origin[0], self.origin[0] + nx * self.cell,
                self.origin[1], self.origin[1] + ny * self.cell)

    def centers(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(X, Y) cell-centre coordinates, each (ny, nx)."""
        ny, nx = self.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.cell
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.cell
        return np.meshgrid(xs, ys)

    def index(self, points: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(rows, cols) of the cells holding `points`; GeometryError if any lies outside."""
        p = as_points(points)
        j = np.floor((p[:, 0] - self.origin[0]) / self.cell).astype(np.intp)
        i = np.floor((p[:, 1] - self.origin[1]) / self.cell).astype(np.intp)
        ny, nx = self.shape
        bad = (i < 0) | (i >= ny) | (j < 0) | (j >= nx)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise GeometryError(f"point ({p[k, 0]:.3f}, {p[k, 1]:.3f}) m lies outside the grid "
                                f"x∈[{self.extent[0]:.3f}, {self.extent[1]:.3f}], "
                                f"y∈[{self.extent[2]:.3f}, {self.extent[3]:.3f}]")
        return i, j

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        p = as_points(points)
        x0, x1, y0, y1 = self.extent
        return (p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1)

    def window(self, center: ArrayLike, radius: float
               ) -> tuple[slice, slice, NDArray[np.float64], NDArray[np.float64]]:
        """Bounding box of the disk (center, radius) clipped to the grid: row and column
        slices and the cell-centre offsets dx (1, w) and dy (h, 1) from the centre."""
        c = as_points(center, "disk centre")[0]
        ny, nx = self.shape
        j0 = int(np.clip(np.floor((c[0] - radius - self.origin[0]) / self.cell), 0, nx))
        j1 = int(np.clip(np.ceil((c[0] + radius - self.origin[0]) / self.cell), 0, nx))
        i0 = int(np.clip(np.floor((c[1] - radius - self.origin[1]) / self.cell), 0, ny))
        i1 = int(np.clip(np.ceil((c[1] + radius - self.origin[1]) / self.cell), 0, ny))
        dx = self.origin[0] + (np.arange(j0, j1) + 0.5) * self.cell - c[0]
        dy = self.origin[1] + (np.arange(i0, i1) + 0.5) * self.cell - c[1]
        return slice(i0, i1), slice(j0, j1), dx[None, :], dy[:, None]

    def grown(self, box: tuple[float, float, float, float], chunk: float,
              multiple: int = 2) -> GridSpec | None:
        """This layout extended, on its own lattice, to cover box (xmin, ymin, xmax, ymax)
        with at least `chunk` [m] to spare on each side it had to grow, by a `multiple` of
        cells (blocks of that many cells, such as the path planner's coarse cells, keep
        their place); None when it covers the box already."""
        x0, x1, y0, y1 = self.extent
        bx0, by0, bx1, by1 = box
        if bx0 >= x0 and by0 >= y0 and bx1 <= x1 and by1 <= y1:
            return None
        cell = self.cell

        def cells(short: float) -> int:
            return multiple * int(np.ceil((short + chunk) / (multiple * cell))) if short > 0 else 0

        left, right = cells(x0 - bx0), cells(bx1 - x1)
        down, up = cells(y0 - by0), cells(by1 - y1)
        ny, nx = self.shape
        return GridSpec((self.origin[0] - left * cell, self.origin[1] - down * cell), cell,
                        (ny + down + up, nx + left + right))

    def offset_in(self, other: GridSpec) -> tuple[int, int]:
        """(row, col) of this layout's cell (0, 0) in `other`, a layout of the same lattice."""
        if not np.isclose(self.cell, other.cell, rtol=1e-12, atol=0.0):
            raise GeometryError(f"grids of cell {self.cell} and {other.cell} m do not share a "
                                "lattice")
        dj = (self.origin[0] - other.origin[0]) / self.cell
        di = (self.origin[1] - other.origin[1]) / self.cell
        if abs(dj - round(dj)) > 1e-6 or abs(di - round(di)) > 1e-6:
            raise GeometryError(f"grid origins {self.origin} and {other.origin} are not a "
                                "whole number of cells apart")
        return round(di), round(dj)

    def sub(self, rows: slice, cols: slice) -> GridSpec:
        """The layout of the block grid[rows, cols] (unit-step slices within the grid)."""
        i0, i1, _ = rows.indices(self.shape[0])
        j0, j1, _ = cols.indices(self.shape[1])
        if i1 <= i0 or j1 <= j0:
            raise GeometryError(f"empty sub-grid rows {i0}:{i1}, cols {j0}:{j1}")
        return GridSpec((self.origin[0] + j0 * self.cell, self.origin[1] + i0 * self.cell),
                        self.cell, (i1 - i0, j1 - j0))


def regrid(values: NDArray[np.generic], old: GridSpec, new: GridSpec,
           fill: float | bool) -> NDArray[np.generic]:
    """`values` laid out on `old`, carried over to `new` (same lattice): the cells both hold
    are copied, the others set to `fill`."""
    if values.shape != old.shape:
        raise GeometryError(f"regrid: values of shape {values.shape} are not on the grid "
                            f"{old.shape}")
    di, dj = old.offset_in(new)
    return block(values, (-di, new.shape[0] - di), (-dj, new.shape[1] - dj), fill)


def block(values: NDArray[np.generic], rows: tuple[int, int], cols: tuple[int, int],
          fill: float | bool) -> NDArray[np.generic]:
    """values[r0:r1, c0:c1] for a block that may reach past the grid (negative or too large
    indices): the cells beyond it hold `fill` (what a grown grid would hold there)."""
    (r0, r1), (c0, c1) = rows, cols
    out = np.full((max(r1 - r0, 0), max(c1 - c0, 0)), fill, dtype=values.dtype)
    ny, nx = values.shape
    a0, a1, b0, b1 = max(r0, 0), min(r1, ny), max(c0, 0), min(c1, nx)
    if a0 < a1 and b0 < b1:
        out[a0 - r0:a1 - r0, b0 - c0:b1 - c0] = values[a0:a1, b0:b1]
    return out
