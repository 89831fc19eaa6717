"""Excitation, propagation model ẑ(r, t), correlation (eq. 3.1) and envelope (eq. 3.2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import hilbert

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.physics.dispersion import lamb_curves
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.physics.material import STEEL
from ugw_slam.physics.propagation import PropagationModel
from ugw_slam.sensing.echo import crosstalk_window, envelope
from ugw_slam.sensing.pipeline import SensingPipeline

RATES = [1.25e6, 500e3]


def _cfg(fs: float) -> Config:
    return Config().replace(**{"signal.sampling_rate": fs})


@pytest.mark.parametrize("fs", RATES)
def test_tone_burst_shape_and_spectrum(fs: float) -> None:
    s = tone_burst(100e3, 2, fs)
    assert len(s) == int(np.floor(2e-5 * fs)) + 1
    assert abs(s[0]) < 1e-12 and np.abs(s).max() <= 1.0
    spec = np.abs(np.fft.rfft(s, 1 << 14))
    f_peak = np.fft.rfftfreq(1 << 14, 1 / fs)[np.argmax(spec)]
    assert f_peak == pytest.approx(100e3, rel=0.1)


def test_tone_burst_rejects_undersampling() -> None:
    with pytest.raises(ConfigError, match="sampling_rate"):
        tone_burst(100e3, 2, 150e3)


@pytest.mark.parametrize("fs", RATES)
def test_single_echo_arrives_at_group_velocity_with_spreading(fs: float) -> None:
    cfg = _cfg(fs).replace(**{"sensing.s0_weight": 0.0})
    model = PropagationModel.from_config(cfg)
    r = np.array([0.4, 0.8])
    z = model.signal(r)
    t_peak = model.time[np.argmax(np.abs(hilbert(z, axis=1)), axis=1)]
    cg = lamb_curves(STEEL, 0.006, [100e3]).group_velocity["A0"][0]
    expected = 2 * r / cg + 1e-5                       # + half the 20 µs burst
    np.testing.assert_allclose(t_peak, expected, rtol=0.03)
    energy = np.sum(z**2, axis=1)
    assert energy[0] / energy[1] == pytest.approx(2.0, rel=0.01)   # 1/√(2r) spreading


def test_dictionary_rows_have_unit_norm() -> None:
    model = PropagationModel.from_config(Config())
    d = model.dictionary(np.linspace(0.05, 2.0, 40))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=1e-12)


@pytest.mark.parametrize("fs", RATES)
@pytest.mark.parametrize("r", [0.2, 0.55, 1.0, 1.6])
def test_envelope_of_single_echo_peaks_at_reflector(fs: float, r: float) -> None:
    """Done-means: the envelope of a simulated single echo peaks within 5 mm of r."""
    cfg = _cfg(fs)
    pipe = SensingPipeline.from_config(cfg)
    z = PropagationModel.from_config(cfg).signal([r])[0]
    corr = pipe.correlator.correlation(z)
    env = envelope(corr)
    assert np.all((env >= 0) & (env <= 1))
    assert corr.max() == pytest.approx(1.0, abs=1e-4)        # eq. 3.1 is a coefficient
    assert abs(pipe.r_grid[np.argmax(env)] - r) <= 0.005


def test_a0_only_model_shows_the_s0_ghost() -> None:
    """The S0 part of one echo correlates with an A0 model at ≈ c_g(A0)/c_g(S0) · d."""
    cfg = Config().replace(**{"sensing.s0_weight": 0.0})
    pipe = SensingPipeline.from_config(cfg)
    d = 0.8
    true = PropagationModel.from_config(Config().replace(**{"sensing.s0_weight": 1.0}))
    env = envelope(pipe.correlator.correlation(true.signal([d])[0]))
    curves = lamb_curves(STEEL, 0.006, [100e3])
    ghost = d * curves.group_velocity["A0"][0] / curves.group_velocity["S0"][0]
    near = (pipe.r_grid > 0.3) & (pipe.r_grid < 0.7)
    assert abs(pipe.r_grid[near][np.argmax(env[near])] - ghost) < 0.03


def test_crosstalk_window_is_smooth_and_bounded() -> None:
    w = crosstalk_window(2000, 1.25e6, 80e-6, 120e-6)
    t = np.arange(2000) / 1.25e6
    assert np.all(w[t < 80e-6] == 0) and np.all(w[t >= 120e-6] == 1)
    assert np.all(np.diff(w) >= 0) and np.max(np.diff(w)) < 0.05
    with pytest.raises(ConfigError, match="crosstalk"):
        crosstalk_window(10, 1e6, 2e-6, 1e-6)
