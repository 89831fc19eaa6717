"""The physical bound: disk-union coverage of a path and the shortest path reaching X %."""

import numpy as np
import pytest

from explorer.experiments.oracle import (
    DiskCoverageRaster,
    grid_bounds,
    grid_trace,
    oracle_distance,
    oracle_from_config,
    sample_polyline,
)
from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate

PLATE = Plate.rectangle(1.7, 1.0)


def test_one_disk_at_the_start_closed_form():
    # nearest edge of (0.2, 0.2) is 0.2 away: coverage π·0.2²/1.7 = 7.39 %
    tr = DiskCoverageRaster(PLATE, 0.01).trace([[0.2, 0.2]])
    assert tr[0] == pytest.approx(np.pi * 0.04 / 1.7, rel=0.01)
    # the inscribed disk of a unit square covers π/4 of it
    square = DiskCoverageRaster(Plate.rectangle(1.0, 1.0), 0.005)
    assert square.trace([[0.5, 0.5]])[0] == pytest.approx(np.pi / 4, rel=0.005)


def test_trace_matches_a_direct_union_and_is_monotone():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0.1, 1.6, 12), rng.uniform(0.1, 0.9, 12)])
    raster = DiskCoverageRaster(PLATE, 0.02)
    tr = raster.trace(pts)
    c = raster.centers
    d = PLATE.signed_distance(pts)
    inside = np.hypot(c[:, None, 0] - pts[None, :, 0], c[:, None, 1] - pts[None, :, 1]) <= d
    direct = np.logical_or.accumulate(inside, axis=1).mean(axis=0)
    np.testing.assert_allclose(tr, direct, atol=1e-12)
    assert np.all(np.diff(tr) >= 0)


def test_trace_is_invariant_under_a_rigid_motion_of_the_plate():
    s, pts = sample_polyline([[0.2, 0.2], [0.5, 0.5], [1.2, 0.5]], 0.02)
    assert s[-1] == pytest.approx(1.12, abs=1e-9) and len(s) == 57
    moved = Plate.rectangle(1.7, 1.0, np.deg2rad(30.0), (0.4, -0.3))
    c, sn = np.cos(np.deg2rad(30.0)), np.sin(np.deg2rad(30.0))
    pts_moved = pts @ np.array([[c, -sn], [sn, c]]).T + [0.4, -0.3]
    a = DiskCoverageRaster(PLATE, 0.01).trace(pts)
    b = DiskCoverageRaster(moved, 0.01).trace(pts_moved)
    np.testing.assert_allclose(a, b, atol=0.005)


@pytest.fixture(scope="module")
def bound():
    return oracle_from_config(Config())  # c70, c80, c83, c90; cached for the benchmark row


def test_default_plate_bound(bound):
    # the rough search: 0.78 / 0.95 / 1.12 m for 70 / 80 / 90 %; ours (first sample,
    # interpolated): 0.80, 0.784 / 0.96, 0.955 / 1.14, 1.140 m
    expected = {0.7: 0.78, 0.8: 0.95, 0.9: 1.12}
    for t, ref in expected.items():
        o = bound[t]
        assert o.distance_m == pytest.approx(ref, abs=0.04), t
        assert o.distance_interpolated_m == pytest.approx(ref, abs=0.03), t
        assert o.distance_m - 0.02 <= o.distance_interpolated_m <= o.distance_m
        assert o.margin == pytest.approx(0.15)
        assert np.all(PLATE.signed_distance(o.waypoints) >= 0.15 - 1e-9)
    # monotone in the target
    d = [bound[t].distance_m for t in (0.7, 0.8, 0.83, 0.9)]
    assert d[0] < d[1] <= d[2] < d[3]


def test_grid_trace_of_one_point_closed_form():
    # n updates label a cell at u = d* − |c − p| when n·logit(p(u)) < logit(δ), with
    # p(u) = β + (0.5 − β)·exp(−u²/2σ²) (eq. 3.7): the disk of radius d* − u*,
    # u* = σ·√(2 ln((0.5 − β)/(q − β))), q = sigmoid(logit(δ)/n)
    config = Config()
    m, n = config.mapping, config.explorer.bootstrap_measurements
    q = 1.0 / (1.0 + np.exp(-np.log(m.delta / (1.0 - m.delta)) / n))
    u = m.sigma * np.sqrt(2.0 * np.log((0.5 - m.beta) / (q - m.beta)))
    square = Plate.rectangle(3.0, 3.0)
    tr = grid_trace(square, [[1.5, 1.5]], config)
    assert tr[0] == pytest.approx(np.pi * (1.5 - u) ** 2 / 9.0, rel=0.01)
    assert 0.01 < u < 0.05


def test_grid_trace_lags_the_disk_union_of_the_same_path():
    s, pts = sample_polyline([[0.2, 0.2], [0.5, 0.5], [1.5, 0.5]], 0.02)
    grid = grid_trace(PLATE, pts, Config())
    disks = DiskCoverageRaster(PLATE, 0.01).trace(pts)
    assert np.all(grid <= disks + 1e-9)
    assert np.all(np.diff(grid) >= -1e-12)        # the ISM only lowers occupancy
    # the grid reaches 70 % a few measurements after the disks do
    lag = s[np.argmax(grid >= 0.7)] - s[np.argmax(disks >= 0.7)]
    assert 0.02 <= lag <= 0.2


def test_grid_bounds_follow_the_bound(bound):
    on_grid = grid_bounds(Config(), bound)
    for t in (0.7, 0.8, 0.83):
        assert bound[t].distance_m < on_grid[t] <= bound[t].distance_m + 0.2, t
    assert on_grid[0.7] < on_grid[0.8]
    assert grid_bounds(Config(), {}) == {}


def test_bound_path_reaches_its_target_and_beats_a_hand_path(bound):
    raster = DiskCoverageRaster(PLATE, 0.01)
    hand_s, hand_pts = sample_polyline([[0.2, 0.2], [0.5, 0.5], [1.2, 0.5]], 0.02)
    hand = raster.trace(hand_pts)
    for t, o in bound.items():
        s, pts = sample_polyline(np.vstack([o.start, o.waypoints]), 0.02, o.distance_m)
        assert s[-1] == pytest.approx(o.distance_m)
        assert raster.trace(pts)[-1] >= t
        reached = np.flatnonzero(hand >= t)
        if len(reached):
            assert o.distance_m <= hand_s[reached[0]] + 1e-9


def test_a_target_met_by_the_first_measurement_costs_nothing():
    o = oracle_distance(PLATE, [0.2, 0.2], 0.05, max_waypoints=1)
    assert o.distance_m == 0.0
    assert o.coverage == pytest.approx(np.pi * 0.04 / 1.7, rel=0.01)


@pytest.mark.parametrize("kwargs, match", [
    ({"target": 0.0}, "target"),
    ({"target": 1.5}, "target"),
    ({"target": 0.7, "margin": -0.1}, "margin"),
    ({"target": 0.7, "max_waypoints": 0}, "max_waypoints"),
    ({"target": 0.7, "measure_step": 0.0}, "measure_step"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(GeometryError, match=match):
        oracle_distance(PLATE, [0.2, 0.2], **kwargs)


def test_start_too_close_to_an_edge():
    with pytest.raises(GeometryError, match="margin"):
        oracle_distance(PLATE, [0.1, 0.5], 0.7, margin=0.15)
    with pytest.raises(GeometryError, match="outside"):
        oracle_distance(PLATE, [1.8, 0.5], 0.7)
    # from the config, the margin shrinks to the start's own clearance
    near = oracle_from_config(Config().replace(**{"explorer.start_x": 0.1}), (0.01,))[0.01]
    assert near.margin == pytest.approx(0.1) and near.distance_m == 0.0
    with pytest.raises(GeometryError, match="cell"):
        DiskCoverageRaster(PLATE, 0.0)


def test_bound_does_not_depend_on_where_the_plate_lies():
    # the default plate rotated by 30° and moved: c70 as on the default plate (0.80 m)
    moved = Plate.rectangle(1.7, 1.0, np.deg2rad(30.0), (0.4, -0.3))
    start = moved.corners[0] + np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6)],
                                         [np.sin(np.pi / 6), np.cos(np.pi / 6)]]) @ [0.2, 0.2]
    o = oracle_distance(moved, start, 0.7)
    assert o.distance_m == pytest.approx(0.80, abs=0.04)
    assert np.all(moved.signed_distance(o.waypoints) >= 0.15 - 1e-9)
