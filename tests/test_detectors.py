"""First-echo detectors: Algorithm 3 as written, matching pursuit, and their accuracy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.signal import find_peaks, peak_prominences

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.evaluation.echo_accuracy import detector_accuracy
from ugw_slam.sensing.detectors import ProminenceDetector, PursuitDetector, _percentile
from ugw_slam.sensing.echo import Correlator
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.simulator import PulseEchoSimulator

R = np.linspace(0.01, 2.0, 200)


def _algorithm3(env: np.ndarray, k: float) -> int | None:
    """Literal Algorithm 3 with scipy: peaks, prominences, percentile, peaks ≥ p, nearest."""
    peaks, _ = find_peaks(env)
    if peaks.size == 0:
        return None
    p = np.percentile(peak_prominences(env, peaks)[0], k)
    return int(find_peaks(env, prominence=p)[0][0])


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, 200, elements=st.floats(0.0, 1.0)), st.floats(0.0, 100.0))
def test_prominence_detector_is_algorithm_3(env: np.ndarray, k: float) -> None:
    i = _algorithm3(env, k)
    got = ProminenceDetector(R, k).detect(env, env, 0.0)
    if i is None:
        assert got is None
    else:
        assert abs(got - R[i]) <= 0.5 * (R[1] - R[0]) + 1e-12


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(1, 50), elements=st.floats(0, 10)), st.floats(0, 100))
def test_percentile_matches_numpy(values: np.ndarray, k: float) -> None:
    assert _percentile(values, k) == pytest.approx(np.percentile(values, k), abs=1e-12)


def test_prominence_picks_the_nearest_prominent_peak() -> None:
    env = np.zeros_like(R)
    for centre, height in [(0.3, 0.2), (0.5, 1.0), (0.9, 0.8), (0.12, 0.02)]:
        env += height * np.exp(-0.5 * ((R - centre) / 0.02) ** 2)
    assert ProminenceDetector(R, 50.0).detect(env, env, 0.0) == pytest.approx(0.5, abs=0.01)
    assert ProminenceDetector(R, 0.0).detect(env, env, 0.0) == pytest.approx(0.12, abs=0.01)
    assert ProminenceDetector(R).detect(np.zeros_like(R), np.zeros_like(R), 0.0) is None


def test_bad_detector_parameters_raise() -> None:
    with pytest.raises(ConfigError, match="percentile"):
        ProminenceDetector(R, 120.0)
    with pytest.raises(ConfigError, match="Gram"):
        PursuitDetector(R, np.eye(3))
    with pytest.raises(ConfigError, match="detector"):
        SensingPipeline.from_config(Config(), detector="magic")


def test_pursuit_avoids_the_s0_ghost_that_fools_algorithm_3() -> None:
    """Sensor 0.5 m from two edges: S0 ghosts at ≈0.57·d precede the true A0 echo."""
    cfg = Config()
    sim = PulseEchoSimulator.from_config(cfg)
    z = sim.measure([0.85, 0.5], np.random.default_rng(0))
    pursuit = SensingPipeline.from_config(cfg, "pursuit").process(z).first_echo
    prominence = SensingPipeline.from_config(cfg, "prominence").process(z).first_echo
    assert pursuit == pytest.approx(0.5, abs=0.01)
    assert prominence == pytest.approx(0.57 * 0.5, abs=0.03)


def test_pure_noise_is_no_echo() -> None:
    pipe = SensingPipeline.from_config(Config())
    rng = np.random.default_rng(4)
    results = [pipe.process(rng.normal(size=pipe.n_samples)).first_echo for _ in range(20)]
    assert results == [None] * 20


def test_the_second_echo_is_the_second_nearest_edge() -> None:
    """`echoes` lists d* first, then the farther echoes in order. Sensor at (0.3, 0.45) on
    the 1.7 × 1.0 m plate: edges 0.30 (left), 0.45 (bottom), 0.55 (top), 1.40 m (right); the
    second echo is the bottom edge's (second-order paths are longer than both their edges).
    Over 300 random positions the second echo is within 3 mm of the second edge in 88 %."""
    cfg = Config()
    sim, pipe = PulseEchoSimulator.from_config(cfg), SensingPipeline.from_config(cfg)
    rng = np.random.default_rng(2)
    for _ in range(5):
        obs = pipe.process(sim.measure(np.array([0.3, 0.45]), rng))
        assert obs.first_echo == pytest.approx(0.30, abs=0.002)
        assert obs.further_echoes[0] == pytest.approx(0.45, abs=0.003)
        assert list(obs.further_echoes) == sorted(obs.further_echoes)
        found = pipe.detector.echoes(obs.correlation, obs.envelope, pipe.noise_floor)
        assert found[:2] == (obs.first_echo, *obs.further_echoes)
        assert len(found) > 2 and list(found) == sorted(found)


@pytest.mark.parametrize("fs", [1.25e6, 500e3])
def test_default_detector_accuracy_small_sample(fs: float) -> None:
    """Done-means thresholds on a smaller sample: median ≤ 1 cm, ≥ 95 % within 3 cm."""
    cfg = Config().replace(**{"signal.sampling_rate": fs})
    rows = {row["detector"]: row for row in detector_accuracy(cfg, positions=80, seed=11)}
    best = rows[cfg.sensing.detector]
    assert best["default"]
    assert best["median_abs_error_m"] <= 0.01
    assert best["share_within_3cm"] >= 0.95
    assert rows["prominence"]["share_within_3cm"] < best["share_within_3cm"]


@pytest.mark.parametrize("overrides", [{"simulation.velocity_scale": 1.03},
                                       {"simulation.s0_weight": 0.4,
                                        "simulation.a0_weight": 0.8}])
def test_default_detector_tolerates_model_mismatch(overrides: dict) -> None:
    """3 % velocity or 2× S0/A0 mismatch between truth and model: still ≥ 95 % within 3 cm."""
    rows = {row["detector"]: row
            for row in detector_accuracy(Config().replace(**overrides), positions=60, seed=5)}
    assert rows["pursuit"]["median_abs_error_m"] <= 0.015
    assert rows["pursuit"]["share_within_3cm"] >= 0.95


@pytest.mark.parametrize("scale", [1e-180, 1e-3, 1.0, 1e5, 1e180])
def test_fast_correlation_equals_float64_eq_3_1(scale: float) -> None:
    """The float32 unit-norm product is eq. 3.1 in float64 to 1e-6, at any signal scale,
    for one record and for a stack; a zero record gives zeros."""
    pipe = SensingPipeline.from_config(Config())
    sim = PulseEchoSimulator.from_config(Config())
    rng = np.random.default_rng(7)
    records = np.stack([pipe.prepare(sim.measure(xy, rng))
                        for xy in [(0.3, 0.4), (0.85, 0.5), (1.4, 0.2)]])
    atoms = pipe.correlator.atoms.astype(np.float64)
    reference = records @ atoms.T / np.linalg.norm(records, axis=1, keepdims=True)
    stack = pipe.correlator.correlation(scale * records)
    np.testing.assert_allclose(stack, reference, rtol=0.0, atol=1e-6)
    for z, ref in zip(records, reference, strict=True):
        np.testing.assert_allclose(pipe.correlator.correlation(scale * z), ref, rtol=0.0,
                                   atol=1e-6)
    assert not np.any(pipe.correlator.correlation(np.zeros(pipe.n_samples)))
    assert not np.any(pipe.correlator.correlation(np.zeros((2, pipe.n_samples))))


def test_skipping_the_blanked_samples_is_exact() -> None:
    """Records zeroed by the crosstalk window skip those dictionary columns; a record that
    is not zero there (a raw record) still correlates with the whole dictionary."""
    pipe = SensingPipeline.from_config(Config())
    blank = pipe.correlator.blank
    assert blank == int(np.flatnonzero(pipe.window > 0.0)[0]) > 0
    whole = Correlator(pipe.r_grid, pipe.correlator.atoms)
    raw = PulseEchoSimulator.from_config(Config()).measure([0.4, 0.3], np.random.default_rng(3))
    assert np.any(raw[:blank])
    for z in (pipe.prepare(raw), raw):
        np.testing.assert_allclose(pipe.correlator.correlation(z), whole.correlation(z),
                                   rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(pipe.correlator.correlation(np.stack([raw, raw])),
                               whole.correlation(np.stack([raw, raw])), rtol=0.0, atol=1e-6)
    with pytest.raises(ConfigError, match="blank"):
        Correlator(pipe.r_grid, pipe.correlator.atoms, blank=pipe.n_samples)
