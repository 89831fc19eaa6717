"""Beamforming map L_T(r, θ) of eq. 3.4: closed-form single-echo maps, incremental = batch."""

from __future__ import annotations

import numpy as np
import pytest

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError, SignalError
from ugw_slam.mapping.beamforming import BeamformingMap, theta_count
from ugw_slam.mapping.grid import GridSpec

R = np.arange(0.0, 2.0 + 1e-9, 0.005)


def make_map(theta_step_deg: float = 0.5) -> BeamformingMap:
    spec = GridSpec.around((0.3, -0.2), 2.2, 0.01)
    return BeamformingMap.for_grid(spec, theta_step=np.deg2rad(theta_step_deg), r_step=0.005,
                                   max_range=2.0)


def bump(d0: float, width: float = 0.02) -> np.ndarray:
    return np.exp(-0.5 * ((R - d0) / width) ** 2)


def test_default_resolution_meets_spec() -> None:
    cfg = Config().mapping
    bmap = make_map(cfg.theta_step_deg)
    assert bmap.n_theta % 4 == 0
    assert 360.0 / bmap.n_theta <= 0.5 + 1e-12
    assert bmap.r_step <= 0.005
    assert np.isclose(bmap.theta[1] - bmap.theta[0], 2 * np.pi / bmap.n_theta)
    assert theta_count(np.deg2rad(0.7)) == 4 * 129  # rounded up to a multiple of 4 rows


def test_single_echo_peaks_at_sensor_plus_distance_for_every_direction() -> None:
    bmap = make_map()
    p = np.array([0.4, 0.1])
    d0 = 0.37
    bmap.add(p, R, bump(d0))
    proj = bmap.normals @ p
    line_r = bmap.line_r()
    peak = line_r[np.arange(bmap.n_theta), np.argmax(bmap.values, axis=1)]
    # nearest grid line to the true one (± the Δr/16 shift quantisation), for every θ
    assert np.max(np.abs(peak - (proj + d0))) <= bmap.r_step * (0.5 + 1 / 16) + 1e-9
    # nothing behind the sensor (r − p·n < 0): the outward-normal convention
    behind = line_r < proj[:, None] - bmap.r_step
    assert np.all(bmap.values[behind] == 0.0)


def test_values_match_direct_evaluation_of_eq_3_4() -> None:
    rng = np.random.default_rng(3)
    bmap = make_map()
    pts = rng.uniform(-0.5, 1.0, size=(6, 2))
    envs = [bump(d, 0.03) + 0.3 * bump(d + 0.4, 0.05) for d in rng.uniform(0.1, 0.8, 6)]
    for p, e in zip(pts, envs, strict=True):
        bmap.add(p, R, e)
    line_r = bmap.line_r()
    expected = np.zeros_like(line_r)
    for p, e in zip(pts, envs, strict=True):
        d = line_r - (bmap.normals @ p)[:, None]
        expected += np.where(d >= 0, np.interp(d, R, e, right=0.0), 0.0)
    # linear interpolation with the shift quantised to Δr/8: error ≤ slope·Δr/16 per echo
    slope = max(np.abs(np.diff(e)).max() for e in envs)
    assert np.max(np.abs(bmap.values - expected)) <= len(pts) * slope / 16 + 1e-5
    assert bmap.count == 6


def test_rebuild_equals_incremental_and_follows_revised_poses() -> None:
    rng = np.random.default_rng(4)
    bmap = make_map()
    pts = rng.uniform(-0.3, 0.8, size=(5, 2))
    pairs = [(R, bump(d)) for d in rng.uniform(0.1, 0.9, 5)]
    for p, (r, e) in zip(pts, pairs, strict=True):
        bmap.add(p, r, e)
    before = bmap.values.copy()
    bmap.rebuild(pts, pairs)
    np.testing.assert_array_equal(bmap.values, before)
    other = make_map()
    moved = pts + np.array([0.05, -0.02])
    for p, (r, e) in zip(moved, pairs, strict=True):
        other.add(p, r, e)
    bmap.rebuild(moved, pairs)
    np.testing.assert_array_equal(bmap.values, other.values)


def test_envelope_on_another_grid_is_resampled() -> None:
    a, b = make_map(), make_map()
    fine = np.arange(0.0, 2.0 + 1e-9, 0.001)
    a.add((0.2, 0.2), R, bump(0.5))
    b.add((0.2, 0.2), fine, np.exp(-0.5 * ((fine - 0.5) / 0.02) ** 2))
    assert np.max(np.abs(a.values - b.values)) < 1e-6


def test_bad_envelopes_and_positions_raise() -> None:
    bmap = make_map()
    with pytest.raises(SignalError, match="shape"):
        bmap.add((0.0, 0.0), R, np.ones(10))
    with pytest.raises(SignalError, match="NaN"):
        bmap.add((0.0, 0.0), R, np.full(R.size, np.nan))
    with pytest.raises(GeometryError, match="outside"):
        bmap.add((50.0, 0.0), R, bump(0.3))
    with pytest.raises(GeometryError):
        bmap.rebuild(np.zeros((2, 2)), [(R, bump(0.3))])


def test_figures_draw_the_map_lines_and_grid() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mapping_synth import lawnmower_world, synthetic_observation

    from ugw_slam.core.geometry import Plate
    from ugw_slam.mapping.mapper import PlateMapper
    from ugw_slam.plotting.mapping import plot_beamforming_map, plot_grid, plot_radius_grid

    plate = Plate.rectangle(0.9, 0.6, 0.2, (0.0, 0.0))
    pts = lawnmower_world(0.9, 0.6, np.rad2deg(0.2), (0.0, 0.0), step=0.15, lane=0.2)
    mapper = PlateMapper(Config(), GridSpec.around(pts[0], 1.2, 0.01), "inplate")
    rng = np.random.default_rng(0)
    for p in pts:
        mapper.update(p, synthetic_observation(plate, p, rng))
    est = mapper.estimate()
    fig, (a, b, c) = plt.subplots(1, 3)
    plot_beamforming_map(a, mapper.beamforming, mapper.filtered_map(), est, r_limits=(-1, 2))
    plot_grid(b, mapper.probability, mapper.spec, plate_true=plate, estimate=est, path=pts,
              echo=mapper.observations[-1].first_echo)
    plot_radius_grid(c, mapper.radius, mapper.spec, rho=0.15)
    assert len(a.images) == 1 and len(a.lines) == 1 and len(a.lines[0].get_xdata()) == 4
    assert len(b.patches) == 3  # true plate, estimate, echo circle
    plt.close(fig)
