"""Frontier points and their validity (thesis sections 3.1.3 and 3.1.6, Algorithm 2).

GetFrontier: the grid is thresholded into in-plate and unknown cells; frontier points are the
in-plate cells that touch an unknown cell (4-neighbourhood), found by a binary dilation of the
unknown mask, i.e. an edge detector on the binary image.

ValidPoints: a frontier point is a valid candidate when its radius-grid value (the smallest
first echo whose disk covered the cell) is at least ρ; the exploration stops when no valid
candidate is left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.mapping.grid import GridSpec


@dataclass(frozen=True)
class Frontiers:
    """Frontier cells (row, col), their centres xy (K, 2) and the ValidPoints flags (K,)."""

    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    xy: NDArray[np.float64]
    valid: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def n_valid(self) -> int:
        return int(np.count_nonzero(self.valid))


def _check_grid(name: str, grid: NDArray, shape: tuple[int, int] | None = None) -> None:
    if grid.ndim != 2:
        raise GeometryError(f"{name}: expected a 2-D grid, got shape {grid.shape}")
    if shape is not None and grid.shape != shape:
        raise GeometryError(f"{name}: shape {grid.shape} does not match the grid {shape}")


def _frontier_window(in_plate: NDArray[np.bool_], unknown: NDArray[np.bool_] | None
                     ) -> tuple[tuple[slice, slice], NDArray[np.bool_]] | None:
    """GetFrontier on the bounding box of the in-plate region grown by one cell: the box and
    its frontier mask, or None when no cell is in-plate."""
    in_plate = np.asarray(in_plate, dtype=bool)
    _check_grid("in_plate", in_plate)
    if unknown is not None:
        unknown = np.asarray(unknown, dtype=bool)
        _check_grid("unknown", unknown, in_plate.shape)
    rows = np.flatnonzero(in_plate.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(in_plate.any(axis=0))
    ny, nx = in_plate.shape
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, ny)
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, nx)
    window = (slice(r0, r1), slice(c0, c1))
    inside = in_plate[window]
    u = ~inside if unknown is None else unknown[window]
    # binary dilation of the unknown cells by the 4-neighbourhood cross (outside: not unknown)
    touches = u.copy()
    touches[1:, :] |= u[:-1, :]
    touches[:-1, :] |= u[1:, :]
    touches[:, 1:] |= u[:, :-1]
    touches[:, :-1] |= u[:, 1:]
    return window, inside & touches


def frontier_mask(in_plate: NDArray[np.bool_],
                  unknown: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """GetFrontier (sec. 3.1.3): in-plate cells with an unknown 4-neighbour.

    `unknown` defaults to every cell that is not in-plate; a grid that also knows cells to
    be outside the plate (ch. 4) passes the cells that are neither in-plate nor outside.
    Cells beyond the grid border count as not unknown. Only the bounding box of the in-plate
    region is processed, so the cost follows the explored area, not the grid size.
    """
    found = _frontier_window(in_plate, unknown)
    out = np.zeros(np.shape(in_plate), dtype=bool)
    if found is not None:
        window, mask = found
        out[window] = mask
    return out


def extract_frontiers(in_plate: NDArray[np.bool_], radius: NDArray[np.float64],
                      spec: GridSpec, rho: float,
                      unknown: NDArray[np.bool_] | None = None) -> Frontiers:
    """GetFrontier followed by ValidPoints(Γ, R, ρ) (sec. 3.1.6): valid iff R(p) ≥ ρ."""
    radius = np.asarray(radius, dtype=float)
    _check_grid("radius", radius, spec.shape)
    _check_grid("in_plate", np.asarray(in_plate), spec.shape)
    if not (np.isfinite(rho) and rho >= 0.0):
        raise GeometryError(f"rho: must be finite and >= 0, got {rho!r}")
    found = _frontier_window(in_plate, unknown)
    if found is None:
        rows = cols = np.zeros(0, dtype=np.intp)
    else:
        (rw, cw), mask = found
        rows, cols = np.nonzero(mask)
        rows, cols = rows + rw.start, cols + cw.start
    xy = np.column_stack([spec.origin[0] + (cols + 0.5) * spec.cell,
                          spec.origin[1] + (rows + 0.5) * spec.cell])
    valid = radius[rows, cols] >= rho
    return Frontiers(rows.astype(np.intp), cols.astype(np.intp), xy.astype(float), valid)


def point_is_valid(in_plate: NDArray[np.bool_], radius: NDArray[np.float64], spec: GridSpec,
                   rho: float, point: NDArray[np.float64]) -> bool:
    """Repetitive re-checking (sec. 3.1.5): is the goal's cell still a valid candidate?

    The goal stays valid while its cell is labelled in-plate and its radius-grid value is at
    least ρ (the radius criterion of sec. 3.1.6).
    """
    if not spec.contains(point)[0]:
        return False
    i, j = spec.index(point)
    return bool(in_plate[i[0], j[0]] and radius[i[0], j[0]] >= rho)
