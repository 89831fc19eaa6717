"""Occupancy grid (eqs. 3.7-3.9, Algorithm 1), radius grid (3.1.6), mask F (3.11), coverage."""

from __future__ import annotations

import numpy as np
import pytest

from ugw_slam.core.geometry import Plate
from ugw_slam.evaluation.coverage import coverage
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.masks import mask_f, region_support, support_function
from ugw_slam.mapping.occupancy import OccupancyGrid, ism_probability, logit
from ugw_slam.mapping.radius import RadiusGrid

BETA, SIGMA, DELTA, CLAMP = 0.2, 0.02, 0.2, 6.0


def grid() -> OccupancyGrid:
    return OccupancyGrid(GridSpec((0.0, 0.0), 0.01, (100, 120)), beta=BETA, sigma=SIGMA,
                         clamp=CLAMP, delta=DELTA)


def cell_distances(g: OccupancyGrid, p: tuple[float, float]) -> np.ndarray:
    x, y = g.spec.centers()
    return np.hypot(x - p[0], y - p[1])


def test_ism_closed_form() -> None:
    d_star = 0.3
    lam = (0.5 - BETA) / (1 - BETA)
    assert np.isclose(ism_probability(d_star, d_star, BETA, SIGMA), 0.5)  # λ: p(d*) = 0.5
    assert np.isclose(ism_probability(0.0, d_star, BETA, SIGMA),
                      BETA + (1 - BETA) * lam * np.exp(-(d_star**2) / (2 * SIGMA**2)))
    assert np.isclose(ism_probability(d_star - SIGMA, d_star, BETA, SIGMA),
                      BETA + (0.5 - BETA) * np.exp(-0.5))
    assert ism_probability(d_star + 1e-6, d_star, BETA, SIGMA) == 0.5
    d = np.linspace(0, d_star, 50)
    assert np.all(np.diff(ism_probability(d, d_star, BETA, SIGMA)) >= 0)  # rises to 0.5 at d*


def test_one_update_adds_the_ism_log_odds_inside_the_disk_only() -> None:
    g = grid()
    p, d_star = (0.55, 0.47), 0.31
    g.update(p, d_star)
    d = cell_distances(g, p)
    inside = d <= d_star
    expected = logit(ism_probability(d, d_star, BETA, SIGMA))
    # tabulated at σ/64: error ≤ max slope of the log-odds × step
    assert np.max(np.abs(g.logodds[inside] - expected[inside])) < 0.02
    assert np.all(g.logodds[~inside] == 0.0)  # cells beyond d* are not updated
    prob = g.probability
    assert np.all(prob[inside] >= BETA - 1e-6) and np.all(prob <= 0.5 + 1e-9)
    # a single echo cannot label a cell below δ = β; two can (0.2 → 1/17 ≈ 0.059)
    assert not g.in_plate.any()
    g.update(p, d_star)
    centre = g.spec.index([p])
    assert np.isclose(prob[centre][0], BETA, atol=1e-6)
    assert np.isclose(g.probability[centre][0], 1 / 17, atol=1e-5)
    assert g.in_plate[d < d_star - 3 * SIGMA].all()


def test_log_odds_are_clamped() -> None:
    g = grid()
    for _ in range(100):
        g.update((0.6, 0.5), 0.2)
    assert g.logodds.min() >= -CLAMP
    assert np.isclose(g.probability.min(), 1 / (1 + np.exp(CLAMP)), rtol=1e-5)


def test_disk_clipped_at_the_grid_border_and_zero_echo() -> None:
    g = grid()
    g.update((0.005, 0.005), 0.5)  # disk mostly off the grid
    d = cell_distances(g, (0.005, 0.005))
    assert np.all((g.logodds != 0) <= (d <= 0.5))
    before = g.logodds.copy()
    g.update((0.605, 0.505), 0.0)  # zero echo at a cell centre: p(d = d*) = 0.5, no change
    np.testing.assert_array_equal(g.logodds, before)


def test_radius_grid_keeps_the_minimum_echo_and_tests_validity() -> None:
    spec = GridSpec((0.0, 0.0), 0.01, (100, 100))
    rg = RadiusGrid(spec)
    rg.update((0.5, 0.5), 0.3)
    rg.update((0.6, 0.5), 0.12)
    x, y = spec.centers()
    d1, d2 = np.hypot(x - 0.5, y - 0.5), np.hypot(x - 0.6, y - 0.5)
    expected = np.where(d2 <= 0.12, 0.12, np.where(d1 <= 0.3, 0.3, np.inf))
    np.testing.assert_array_equal(rg.values, expected)
    rho = 0.15
    np.testing.assert_array_equal(rg.valid(rho), expected >= rho)
    assert rg.valid_points([[0.6, 0.5], [0.3, 0.5], [0.95, 0.95]], rho).tolist() == [
        False, True, True]


def test_mask_f_is_the_support_function_of_the_in_plate_cells() -> None:
    spec = GridSpec((-1.0, -1.0), 0.01, (200, 200))
    x, y = spec.centers()
    region = (np.hypot(x - 0.2, y + 0.1) < 0.35) | ((np.abs(x + 0.5) < 0.1) & (np.abs(y) < 0.3))
    bmap = BeamformingMap.for_grid(spec, theta_step=np.deg2rad(1.0), r_step=0.005,
                                   max_range=1.0)
    h = region_support(region, spec, bmap.normals)
    brute = support_function(np.stack([x[region], y[region]], axis=1), bmap.normals)
    np.testing.assert_allclose(h, brute, atol=1e-12)
    f = mask_f(bmap, h)
    line_r = bmap.line_r()
    assert np.all(f == (line_r >= h[:, None]))
    # a line through an in-plate cell is filtered, one just outside the region is kept
    k = 0  # θ = 0: x·1 ≤ r
    assert not f[k, np.searchsorted(line_r[k], 0.2)]
    assert f[k, np.searchsorted(line_r[k], 0.2 + 0.36)]


def test_coverage_and_error_coverage() -> None:
    spec = GridSpec((-0.5, -0.5), 0.01, (200, 300))
    plate = Plate.rectangle(1.0, 0.6, 0.0, (0.0, 0.0))
    x, y = spec.centers()
    truth = plate.contains(np.stack([x.ravel(), y.ravel()], axis=1)).reshape(x.shape)
    cov, err = coverage(truth, spec, plate)
    assert np.isclose(cov, 1.0) and err == 0.0
    half = truth & (x < 0.5)
    outside = (x > 1.2) & (x < 1.3) & (y > 0) & (y < 0.3)  # 0.1 × 0.3 m off the plate
    cov, err = coverage(half | outside, spec, plate)
    assert np.isclose(cov, 0.5, atol=1e-9)
    assert np.isclose(err, 0.03 / 0.6, atol=1e-9)
    assert coverage(np.zeros(spec.shape, bool), spec, plate) == (0.0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        coverage(np.zeros((3, 3), bool), spec, plate)
