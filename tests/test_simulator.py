"""Pulse-echo simulator: image-source geometry, noise, crosstalk, mismatch and outliers."""

from __future__ import annotations

import numpy as np
import pytest

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.simulator import PulseEchoSimulator

RATES = [1.25e6, 500e3]


def _sim(**overrides: object) -> tuple[PulseEchoSimulator, SensingPipeline]:
    cfg = Config().replace(**overrides) if overrides else Config()
    return PulseEchoSimulator.from_config(cfg), SensingPipeline.from_config(cfg)


def test_rectangle_first_and_second_order_paths() -> None:
    sim, _ = _sim()
    x, y, w, h = 0.3, 0.4, 1.7, 1.0
    r, order = sim.echoes([x, y])
    np.testing.assert_allclose(np.sort(r[order == 1]), np.sort([x, y, w - x, h - y]))
    corners = [np.hypot(x, y), np.hypot(w - x, y), np.hypot(w - x, h - y), np.hypot(x, h - y)]
    # one image per corner (both bounce orders coincide), two per pair of opposite edges
    np.testing.assert_allclose(np.sort(r[order == 2]), np.sort(corners + [w, w, h, h]))


def test_rotated_offset_plate_has_the_same_echoes() -> None:
    cfg = Config()
    plate = Plate.rectangle(1.7, 1.0, np.deg2rad(30.0), (2.0, -1.0))
    sim = PulseEchoSimulator.from_config(cfg, plate)
    a = np.deg2rad(30.0)
    p = np.array([2.0, -1.0]) + np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ [
        0.3, 0.4]
    r, _ = sim.echoes(p)
    r0, _ = PulseEchoSimulator.from_config(cfg).echoes([0.3, 0.4])
    np.testing.assert_allclose(np.sort(r), np.sort(r0), atol=1e-9)
    assert sim.nearest_edge_distance(p) == pytest.approx(0.3)


def test_convex_polygon_only_keeps_reflections_on_the_segments() -> None:
    tri = Plate(np.array([[0.0, 0.0], [2.0, 0.0], [0.2, 1.0]]))
    sim = PulseEchoSimulator.from_config(Config(), tri)
    r, order = sim.echoes([0.3, 0.2])
    d = tri.edge_distances([0.3, 0.2])[0]
    assert np.all(np.isin(np.round(r[order == 1], 12), np.round(d, 12)))
    assert r[order == 1].min() == pytest.approx(d.min())


def test_sensor_outside_the_plate_raises() -> None:
    sim, _ = _sim()
    with pytest.raises(GeometryError, match="not inside"):
        sim.measure([1.8, 0.5], np.random.default_rng(0))


def test_noise_std_follows_snr_and_is_seeded() -> None:
    sim, _ = _sim(**{"simulation.crosstalk": False, "simulation.snr_db": 20.0})
    clean = sim.measure([0.4, 0.5])
    noisy = sim.measure([0.4, 0.5], np.random.default_rng(7))
    np.testing.assert_array_equal(noisy, sim.measure([0.4, 0.5], np.random.default_rng(7)))
    peak = sim.echo_peak(0.4)
    assert np.std(noisy - clean) == pytest.approx(0.1 * peak, rel=0.06)
    # The strongest echo (the nearest edge's) has the reference peak.
    assert np.abs(clean).max() >= 0.9 * peak


def test_crosstalk_is_large_near_zero_and_removed_by_the_window() -> None:
    sim, pipe = _sim()
    raw = sim.measure([0.5, 0.5])
    t = sim.model.time
    assert np.abs(raw[t < 40e-6]).max() > 9.0 * sim.echo_peak(0.5)
    assert np.all(pipe.prepare(raw)[t < 80e-6] == 0.0)


@pytest.mark.parametrize("fs", RATES)
def test_crosstalk_removal_limits_detection_below_15cm(fs: float) -> None:
    """As in the lab: the window that removes the direct wave hides echoes from ≲ 13 cm."""
    sim, pipe = _sim(**{"signal.sampling_rate": fs})
    rng = np.random.default_rng(1)
    for d in (0.06, 0.09, 0.11):
        est = pipe.process(sim.measure([d, 0.45], rng)).first_echo
        assert est is None or abs(est - d) > 0.05
    for d in (0.15, 0.2):
        est = pipe.process(sim.measure([d, 0.45], rng)).first_echo
        assert est is not None and abs(est - d) < 0.01
    clean_sim, clean_pipe = _sim(**{"signal.sampling_rate": fs,
                                    "sensing.crosstalk_window_start": 0.0,
                                    "sensing.crosstalk_window_end": 0.0,
                                    "simulation.crosstalk": False})
    est = clean_pipe.process(clean_sim.measure([0.09, 0.45], rng)).first_echo
    assert est == pytest.approx(0.09, abs=0.01)       # without crosstalk it would be seen


def test_velocity_mismatch_scales_the_detected_distance() -> None:
    """True waves 5 % faster than the model arrive earlier: d* ≈ d / 1.05."""
    sim, pipe = _sim(**{"simulation.velocity_scale": 1.05})
    d = 0.4
    est = pipe.process(sim.measure([d, 0.5], np.random.default_rng(2))).first_echo
    assert est == pytest.approx(d / 1.05, abs=0.005)


def test_dropped_and_spurious_echo_outliers() -> None:
    rng = np.random.default_rng(3)
    sim, pipe = _sim(**{"simulation.dropout_rate": 1.0})
    assert pipe.process(sim.measure([0.3, 0.45], rng)).first_echo == pytest.approx(
        0.45, abs=0.01)                                # the nearest edge's echo is gone
    sim, pipe = _sim(**{"simulation.outlier_rate": 1.0})
    est = pipe.process(sim.measure([0.6, 0.5], rng)).first_echo
    assert 0.3 * 0.5 - 0.01 <= est <= 0.9 * 0.5 + 0.01   # spurious echo before the true one
