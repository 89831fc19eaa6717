"""The maps grow with what the echoes touch: layouts, carried-over arrays, and invariance.

A mapper that starts on a small square and grows must hold exactly what a mapper on one
large fixed grid holds (same lattice), and its rectangle estimate must be the same."""

from __future__ import annotations

import numpy as np
import pytest
from mapping_synth import lawnmower_world, synthetic_observation

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec, block, regrid
from ugw_slam.mapping.mapper import GROW_CHUNK, MAX_GRID_SIDE, PlateMapper, first_layout
from ugw_slam.mapping.rectangle import rectangle_errors

SPEC = GridSpec((0.0, 0.0), 0.1, (3, 4))   # x ∈ [0, 0.4], y ∈ [0, 0.3]


def test_grown_covers_the_box_in_whole_even_cells_on_the_same_lattice():
    assert SPEC.grown((0.05, 0.05, 0.35, 0.25), chunk=0.2) is None
    new = SPEC.grown((-0.05, 0.05, 0.35, 0.62), chunk=0.2)
    # left short by 0.05 → 0.25 m → 3 cells → 4 (even); up short by 0.32 → 0.52 → 6 cells
    assert new is not None and new.cell == 0.1
    np.testing.assert_allclose(new.origin, (-0.4, 0.0))
    assert new.shape == (3 + 6, 4 + 4)
    assert SPEC.offset_in(new) == (0, 4)
    x0, x1, y0, y1 = new.extent
    assert x0 <= -0.05 - 0.2 and y1 >= 0.62 + 0.2 and x1 == pytest.approx(0.4)


def test_regrid_and_block_copy_the_overlap_and_fill_the_rest():
    values = np.arange(12.0).reshape(3, 4)
    new = GridSpec((-0.2, -0.1), 0.1, (5, 7))
    out = regrid(values, SPEC, new, -1.0)
    np.testing.assert_array_equal(out[1:4, 2:6], values)
    assert np.count_nonzero(out == -1.0) == 5 * 7 - 12
    np.testing.assert_array_equal(block(values, (-1, 2), (2, 6), 9.0),
                                  [[9, 9, 9, 9], [2, 3, 9, 9], [6, 7, 9, 9]])
    with pytest.raises(GeometryError, match="not a whole number of cells"):
        SPEC.offset_in(GridSpec((0.05, 0.0), 0.1, (3, 4)))
    with pytest.raises(GeometryError, match="do not share a lattice"):
        regrid(values, SPEC, GridSpec((0.0, 0.0), 0.05, (6, 8)), 0.0)


def test_a_grown_beamforming_map_keeps_every_vote_on_its_line():
    rng = np.random.default_rng(3)
    plate = Plate.rectangle(3.0, 1.2)
    path = np.array([[0.3, 0.3], [1.2, 0.6], [2.7, 0.9]])
    small = BeamformingMap((0.3, 0.3), 0.5, theta_step=np.deg2rad(2), r_step=0.005,
                           max_range=2.0)
    big = BeamformingMap((0.3, 0.3), 6.0, theta_step=np.deg2rad(2), r_step=0.005,
                         max_range=2.0)
    grew = []
    for p in path:
        obs = synthetic_observation(plate, p, rng)
        grew.append(small.cover(p, chunk=0.3))
        small.add(p, obs.r_grid, obs.envelope)
        big.add(p, obs.r_grid, obs.envelope)
    # the grown map spans the third sensor's range; on its columns it equals the big one
    assert small.rho[-1] >= np.hypot(*(path[2] - path[0])) + 2.0
    k = (big.rho.size - small.rho.size) // 2
    np.testing.assert_array_equal(small.values, big.values[:, k:k + small.rho.size])
    assert grew == [True, True, True] and not small.cover(path[1])   # wide enough now


@pytest.mark.parametrize("grid", ["occupancy", "inplate"])
def test_a_growing_mapper_equals_one_on_a_large_fixed_grid(grid):
    cfg = Config().replace(**{"plate.width": 3.0, "plate.height": 1.5})
    plate = Plate.rectangle(3.0, 1.5)
    path = lawnmower_world(3.0, 1.5, 0.0, (0.0, 0.0), step=0.15, lane=0.3)
    start = path[0]
    grown = PlateMapper(cfg, first_layout(start, cfg.mapping.cell_size), grid)
    fixed = PlateMapper(cfg, GridSpec.around(start, 3.5, cfg.mapping.cell_size), grid)
    first = grown.spec
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    for p in path:
        grown.update(p, synthetic_observation(plate, p, rng_a))
        fixed.update(p, synthetic_observation(plate, p, rng_b))
    spec = grown.spec
    assert spec.shape[0] > first.shape[0] and spec.shape[1] > first.shape[1]
    # the grids hold the plate and what the echoes touched, not the 7 m square
    assert spec.shape[0] * spec.shape[1] < 0.4 * fixed.spec.shape[0] * fixed.spec.shape[1]
    x0, x1, y0, y1 = spec.extent
    assert x0 <= 0.0 and x1 >= 3.0 and y0 <= 0.0 and y1 >= 1.5
    # cell centres of the two layouts differ by float rounding (~1e-16 m), which can move a
    # cell by one step of a model table (measured: ≤ 0.0083 in log-odds, in-plate grid only)
    logodds, radius, in_plate = (regrid(a, spec, fixed.spec, f) for a, f in
                                 ((grown.grid.logodds, 0.0), (grown.radius, np.inf),
                                  (grown.in_plate, False)))
    np.testing.assert_allclose(logodds, fixed.grid.logodds, rtol=0, atol=0.01)
    np.testing.assert_array_equal(radius, fixed.radius)
    np.testing.assert_array_equal(in_plate, fixed.in_plate)
    a, b = grown.estimate(), fixed.estimate()
    assert a is not None and b is not None
    np.testing.assert_allclose(a.plate.corners, b.plate.corners, rtol=0, atol=1e-9)
    corner_error, _ = rectangle_errors(a, plate)
    assert corner_error < 0.01


def test_a_position_the_maps_cannot_grow_to_is_a_clear_error():
    cfg = Config()
    mapper = PlateMapper(cfg, first_layout((0.2, 0.2), cfg.mapping.cell_size))
    assert mapper.within_reach([[0.2, 0.2], [10.0, 2.5]])
    assert not mapper.within_reach([[0.2, 0.2], [MAX_GRID_SIDE, 0.2]])
    obs = synthetic_observation(Plate.rectangle(1.0, 1.0), np.array([0.5, 0.5]),
                                np.random.default_rng(0))
    with pytest.raises(GeometryError, match=r"sensor_xy \(45\.000, 0\.200\) m: the maps would "
                                            "grow past 40 m"):
        mapper.update(np.array([45.0, 0.2]), obs)
    assert mapper.count == 0 and mapper.spec.shape == (int(2 * GROW_CHUNK / 0.01),) * 2
