"""Coverage metrics against the true plate (docs/result-format.md, "ugw explore").

coverage       = area of cells labelled in-plate whose centre lies inside the true plate,
                 over the true plate's area;
error coverage = area of cells labelled in-plate whose centre lies outside the true plate,
                 over the same true plate area (so both are shares of the plate).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec


def coverage(in_plate: NDArray[np.bool_], spec: GridSpec,
             plate_true: Plate) -> tuple[float, float]:
    """(coverage, error_coverage) of a labelled grid as shares of the true plate area."""
    mask = np.asarray(in_plate)
    if mask.shape != tuple(spec.shape):
        raise GeometryError(f"coverage: in_plate has shape {mask.shape}, grid is {spec.shape}")
    i, j = np.nonzero(mask)
    if i.size == 0:
        return 0.0, 0.0
    pts = np.stack([spec.origin[0] + (j + 0.5) * spec.cell,
                    spec.origin[1] + (i + 0.5) * spec.cell], axis=1)
    inside = plate_true.contains(pts)
    cell_area = spec.cell * spec.cell
    area = plate_true.area
    n_in = int(np.count_nonzero(inside))
    return n_in * cell_area / area, (inside.size - n_in) * cell_area / area
