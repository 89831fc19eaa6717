"""Bad signals → SignalError naming the problem, or a documented "no echo"; never garbage."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ugw_slam.core.config import Config
from ugw_slam.core.errors import SignalError
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.simulator import PulseEchoSimulator

CFG = Config()
PIPE = SensingPipeline.from_config(CFG)
N = PIPE.n_samples
SIM = PulseEchoSimulator.from_config(CFG)
GOOD = SIM.measure([0.4, 0.5], np.random.default_rng(0))
SETTINGS = settings(max_examples=40, deadline=None)


@SETTINGS
@given(st.integers(0, N - 1), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_nan_or_inf_raises(index: int, bad: float) -> None:
    z = GOOD.copy()
    z[index] = bad
    with pytest.raises(SignalError, match="NaN or inf"):
        PIPE.process(z)


def test_empty_raises() -> None:
    with pytest.raises(SignalError, match="empty"):
        PIPE.process(np.array([]))


@SETTINGS
@given(st.floats(-1e6, 1e6, allow_nan=False), st.integers(N, 2 * N))
def test_constant_raises(value: float, n: int) -> None:
    with pytest.raises(SignalError, match="constant"):
        PIPE.process(np.full(n, value))


@SETTINGS
@given(st.integers(1, N - 1))
def test_too_short_raises(n: int) -> None:
    with pytest.raises(SignalError, match="too short"):
        PIPE.process(GOOD[:n])


@SETTINGS
@given(st.floats(0.05, 0.8))
def test_clipped_raises(level: float) -> None:
    t = SIM.model.time
    peak = np.abs(GOOD[t > 120e-6]).max()
    z = np.clip(GOOD, -level * peak, level * peak)
    with pytest.raises(SignalError, match="clipped"):
        PIPE.process(z)


def test_clipped_crosstalk_alone_is_harmless() -> None:
    t = SIM.model.time
    late = np.abs(GOOD[t > 80e-6]).max()
    z = np.clip(GOOD, -1.5 * late, 1.5 * late)      # only the direct wave hits the rail
    assert PIPE.process(z).first_echo == pytest.approx(0.4, abs=0.01)


def test_wrong_sampling_rate_raises() -> None:
    with pytest.raises(SignalError, match="500000 Hz"):
        PIPE.process(GOOD, sampling_rate=500e3)
    slow = Config().replace(**{"signal.sampling_rate": 500e3})
    z = PulseEchoSimulator.from_config(slow).measure([0.4, 0.5], np.random.default_rng(0))
    with pytest.raises(SignalError, match="wrong sampling rate"):
        PIPE.process(z)                               # 800 samples for a 2000-sample record
    assert PIPE.process(GOOD, sampling_rate=1.25e6).first_echo == pytest.approx(0.4, abs=0.01)


@pytest.mark.parametrize("bad", [np.zeros((2, N)), np.zeros(N, complex) + 1j, ["a"] * N])
def test_not_a_real_1d_record_raises(bad: object) -> None:
    with pytest.raises(SignalError, match="signal"):
        PIPE.process(bad)


@SETTINGS
@given(arrays(np.float64, st.integers(N, N + 500),
              elements=st.floats(allow_nan=False, allow_infinity=False)))
def test_any_finite_record_gives_a_valid_observation(z: np.ndarray) -> None:
    try:
        obs = PIPE.process(z)
    except SignalError:
        return                                        # constant or clipped: named error
    assert obs.correlation.shape == obs.envelope.shape == PIPE.r_grid.shape
    assert np.all(np.isfinite(obs.correlation)) and np.all(np.abs(obs.correlation) <= 1 + 1e-6)
    assert np.all((obs.envelope >= 0) & (obs.envelope <= 1))
    assert obs.first_echo is None or PIPE.r_grid[0] <= obs.first_echo <= PIPE.r_grid[-1]


@SETTINGS
@given(st.integers(1, 90))
def test_record_that_is_zero_after_the_window_is_no_echo(n: int) -> None:
    z = np.zeros(N)
    z[:n] = 1.0                                       # only the direct wave, before 80 µs
    obs = PIPE.process(z)
    assert obs.first_echo is None and np.all(obs.envelope == 0)


@pytest.mark.parametrize("scale", [1e-300, 1e-30, 1e30, 1e300])
def test_result_does_not_depend_on_the_signal_scale(scale: float) -> None:
    ref = PIPE.process(GOOD)
    obs = PIPE.process(GOOD * scale)
    np.testing.assert_allclose(obs.correlation, ref.correlation, atol=1e-6)
    assert obs.first_echo == pytest.approx(ref.first_echo, abs=1e-4)


def test_longer_record_is_cut_and_float32_accepted() -> None:
    z = np.concatenate([GOOD, np.ones(300)]).astype(np.float32)
    assert PIPE.process(z).first_echo == pytest.approx(0.4, abs=0.01)
