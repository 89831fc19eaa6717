"""Frontier extraction (GetFrontier) and ValidPoints on hand-made grids."""

import numpy as np
import pytest

from explorer.planning.frontiers import extract_frontiers, frontier_mask, point_is_valid
from ugw_slam.core.errors import GeometryError
from ugw_slam.mapping.grid import GridSpec


def test_square_region_frontier_is_its_border_ring():
    in_plate = np.zeros((10, 12), bool)
    in_plate[2:7, 3:9] = True          # 5 x 6 block
    mask = frontier_mask(in_plate)
    # the ring of a 5 x 6 block has 2*5 + 2*6 - 4 = 18 cells; the 3 x 4 interior is not frontier
    assert mask.sum() == 18
    assert not mask[3:6, 4:8].any()
    assert mask[2, 3] and mask[6, 8] and mask[4, 3]
    assert not (mask & ~in_plate).any()


def test_disk_frontier_lies_on_the_circle():
    spec = GridSpec((0.0, 0.0), 0.01, (101, 101))
    x, y = spec.centers()
    in_plate = np.hypot(x - 0.505, y - 0.505) <= 0.3
    fr = extract_frontiers(in_plate, np.full(spec.shape, np.inf), spec, rho=0.15)
    r = np.hypot(fr.xy[:, 0] - 0.505, fr.xy[:, 1] - 0.505)
    assert len(fr) > 100
    assert r.min() > 0.3 - 0.015 and r.max() <= 0.3 + 1e-9
    assert fr.valid.all()


def test_known_outside_cells_are_not_frontier():
    in_plate = np.zeros((6, 6), bool)
    in_plate[1:5, 1:5] = True
    unknown = ~in_plate
    unknown[:, :1] = False               # left column known to be outside the plate
    mask = frontier_mask(in_plate, unknown)
    assert not mask[2:4, 1].any()         # left side of the block touches only "outside"
    assert mask[1, 1] and mask[2:4, 4].all()


def test_valid_points_use_radius_threshold():
    spec = GridSpec((0.0, 0.0), 0.1, (5, 5))
    in_plate = np.zeros((5, 5), bool)
    in_plate[1:4, 1:4] = True
    radius = np.full((5, 5), 0.5)
    radius[1, 1:4] = 0.1                  # bottom row saw a close edge
    fr = extract_frontiers(in_plate, radius, spec, rho=0.15)
    assert len(fr) == 8 and fr.n_valid == 5
    assert np.all(fr.valid == (fr.rows != 1))
    assert point_is_valid(in_plate, radius, spec, 0.15, np.array([0.25, 0.35]))
    assert not point_is_valid(in_plate, radius, spec, 0.15, np.array([0.25, 0.15]))
    assert not point_is_valid(in_plate, radius, spec, 0.15, np.array([0.05, 0.05]))  # unknown
    assert not point_is_valid(in_plate, radius, spec, 0.15, np.array([9.0, 9.0]))    # off grid


def test_empty_grid_and_bad_input():
    spec = GridSpec((0.0, 0.0), 0.1, (4, 4))
    fr = extract_frontiers(np.zeros((4, 4), bool), np.full((4, 4), np.inf), spec, 0.15)
    assert len(fr) == 0 and fr.xy.shape == (0, 2)
    with pytest.raises(GeometryError, match="radius"):
        extract_frontiers(np.zeros((4, 4), bool), np.zeros((3, 4)), spec, 0.15)
    with pytest.raises(GeometryError, match="rho"):
        extract_frontiers(np.zeros((4, 4), bool), np.zeros((4, 4)), spec, -1.0)
