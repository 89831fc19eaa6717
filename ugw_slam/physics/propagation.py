"""Propagation model ẑ(r, t): the pulse-echo signal expected from a reflector at distance r.

Built in the frequency domain (section 3.1.1 and its reference [3]): the excitation spectrum
S(ω), shaped by the transducer pair's pulse-echo response H(ω), travels the round trip 2r in
every mode m with its own dispersive wavenumber k_m(ω),

    Ẑ(r, ω) = S(ω)·H(ω) · Σ_m w_m · exp(−i k_m(ω) · 2r) · 10^(−α·2r/20) / √(2r),

(mode weights w_m, geometric spreading 1/√(2r) of a cylindrical wave, attenuation α [dB/m],
the same at every frequency) and ẑ(r, t) is its inverse real FFT. The FFT is zero-padded to
twice the record so that late dispersive tails do not wrap around; only the band where |S|
exceeds 10⁻³ of its peak is evaluated.

The model's parameters, relative to the stated plate (`PropagationParams`): a uniform
velocity scale v (k_m → k_m / v), the thickness d (k_m(f) = K_m(f·d)/(d·v) from the unit
curves, `ugw_slam.physics.dispersion.unit_curves`: no Rayleigh–Lamb solve per model), the
transducer centre f_t = f_c·(1 + shift) and its −6 dB bandwidth B (relative to f_t):
H(f) = exp(−4 ln 2 · (f − f_t)² / (B·f_t)²), zero phase, 1/2 at f_t ± B·f_t/2 (B = None:
H = 1), and α. A new model costs one spline evaluation and one FFT of the burst.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import irfft, next_fast_len, rfft, rfftfreq

from ugw_slam.core.errors import ConfigError
from ugw_slam.physics.dispersion import MODES, unit_curves
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.physics.material import Material

if TYPE_CHECKING:
    from ugw_slam.core.config import Config

FloatArray = NDArray[np.float64]
BAND_THRESHOLD = 1e-3
#: nepers per decibel of amplitude, ln(10)/20
NEPER_PER_DB = float(np.log(10.0) / 20.0)


@dataclass(frozen=True)
class PropagationParams:
    """The parameters of a model beside the material and signal (module docstring):
    velocity scale v [-], thickness d [m], transducer centre shift [-] and −6 dB bandwidth
    [-] (None: flat), attenuation α [dB/m]."""

    velocity_scale: float
    thickness: float
    transducer_center_shift: float = 0.0
    transducer_bandwidth: float | None = None
    attenuation_db_per_m: float = 0.0


def transducer_response(frequency: ArrayLike, center_frequency: float, shift: float,
                        bandwidth: float | None) -> FloatArray:
    """H(f) = exp(−4 ln 2 (f − f_t)² / (B f_t)²), f_t = f_c (1 + shift); 1 for B = None."""
    f = np.asarray(frequency, dtype=float)
    if bandwidth is None:
        return np.ones_like(f)
    f_t = center_frequency * (1.0 + shift)
    return np.exp(-4.0 * np.log(2.0) * ((f - f_t) / (bandwidth * f_t)) ** 2)


@dataclass(frozen=True, eq=False)
class PropagationModel:
    """ẑ(r, t) for one plate, excitation and sampling; `mode_weights` maps "A0"/"S0" → w_m.

    `velocity_scale` multiplies every phase and group velocity (k_m → k_m / scale: the
    same as both bulk velocities and the thickness × scale); `center_frequency` is the
    burst's f_c, the reference of the transducer shift; the transducer and attenuation
    parameters are those of the module docstring.
    """

    material: Material
    thickness: float
    sampling_rate: float
    n_samples: int
    excitation: FloatArray
    mode_weights: tuple[tuple[str, float], ...] = (("A0", 1.0), ("S0", 0.2))
    velocity_scale: float = 1.0
    center_frequency: float | None = None
    transducer_center_shift: float = 0.0
    transducer_bandwidth: float | None = None
    attenuation_db_per_m: float = 0.0
    n_fft: int = field(init=False)
    band: slice = field(init=False)
    frequency: FloatArray = field(init=False)      # band frequencies [Hz]
    spectrum: NDArray[np.complex128] = field(init=False)  # S(ω)·H(ω) on the band
    wavenumber: dict[str, FloatArray] = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_samples, int | np.integer) and self.n_samples >= 16):
            raise ConfigError(f"signal record: need at least 16 samples, got {self.n_samples!r}")
        for name, w in self.mode_weights:
            if name not in MODES or not (np.isfinite(w) and w >= 0.0):
                raise ConfigError(f"mode weight {name}={w!r}: modes are {MODES}, weights ≥ 0")
        if not (np.isfinite(self.velocity_scale) and self.velocity_scale > 0.0):
            raise ConfigError(f"velocity_scale: must be positive, got {self.velocity_scale!r}")
        if not (np.isfinite(self.thickness) and self.thickness > 0.0):
            raise ConfigError(f"plate thickness: must be positive, got {self.thickness!r}")
        for name, value in (("transducer_center_shift", self.transducer_center_shift),
                            ("attenuation_db_per_m", self.attenuation_db_per_m)):
            if not np.isfinite(value):
                raise ConfigError(f"{name}: must be finite, got {value!r}")
        if self.attenuation_db_per_m < 0.0 or not -1.0 < self.transducer_center_shift:
            raise ConfigError(f"propagation: need attenuation ≥ 0 and a shift > −1, got "
                              f"{self.attenuation_db_per_m!r}, {self.transducer_center_shift!r}")
        if self.transducer_bandwidth is not None and not (
                np.isfinite(self.transducer_bandwidth) and self.transducer_bandwidth > 0.0):
            raise ConfigError(f"transducer_bandwidth: must be positive or None, got "
                              f"{self.transducer_bandwidth!r}")
        if self.transducer_bandwidth is not None and self.center_frequency is None:
            raise ConfigError("transducer_bandwidth: the model needs the burst's "
                              "center_frequency")
        n_fft = next_fast_len(2 * int(self.n_samples) + len(self.excitation), real=True)
        full = rfft(np.asarray(self.excitation, dtype=float), n_fft)
        freqs = rfftfreq(n_fft, 1.0 / self.sampling_rate)
        strong = np.flatnonzero((np.abs(full) >= BAND_THRESHOLD * np.abs(full).max())
                                & (freqs > 0.0))
        band = slice(int(strong[0]), int(strong[-1]) + 1)
        f_band = freqs[band]
        # k from the unit curves (f·d similarity, uniform velocity scale; docs/decisions.md)
        curves = unit_curves(self.material, float(f_band[-1]) * float(self.thickness))
        k = {m: curves.wavenumber(m, f_band, self.thickness, self.velocity_scale)
             for m in MODES}
        if self.transducer_bandwidth is not None:
            full = full * self.response(freqs)
        for name, value in (("n_fft", n_fft), ("band", band), ("frequency", f_band),
                            ("spectrum", full[band]), ("wavenumber", k)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(cls, cfg: Config, *, weights: str = "sensing",
                    params: PropagationParams | None = None) -> PropagationModel:
        """The detector's model: [sensing] mode weights, [propagation] parameters (or the
        simulator's truth with weights="simulation": [simulation] weights and parameters);
        `params` replaces the section's parameters."""
        if weights not in ("sensing", "simulation"):
            raise ConfigError(f"weights: expected 'sensing' or 'simulation', got {weights!r}")
        section = cfg.sensing if weights == "sensing" else cfg.simulation
        if params is None:
            params = config_params(cfg, weights)
        fs = cfg.signal.sampling_rate
        return _cached_model(Material.from_config(cfg.material), fs,
                             int(round(cfg.signal.record_duration * fs)),
                             cfg.signal.center_frequency, cfg.signal.cycles,
                             (("A0", section.a0_weight), ("S0", section.s0_weight)), params)

    @property
    def params(self) -> PropagationParams:
        """The model's `PropagationParams`."""
        return PropagationParams(self.velocity_scale, self.thickness,
                                 self.transducer_center_shift, self.transducer_bandwidth,
                                 self.attenuation_db_per_m)

    def response(self, frequency: ArrayLike) -> FloatArray:
        """The transducer pair's pulse-echo response H(f) (module docstring)."""
        fc = 1.0 if self.center_frequency is None else self.center_frequency
        return transducer_response(frequency, fc, self.transducer_center_shift,
                                   self.transducer_bandwidth)

    def group_velocity(self, mode: str, frequency: ArrayLike) -> FloatArray:
        """The model's group velocity c_g(f) = v·C_g(f·d) of `mode` [m/s]."""
        f = np.asarray(frequency, dtype=float)
        return unit_curves(self.material, float(np.max(f)) * self.thickness).group_velocity(
            mode, f, self.thickness, self.velocity_scale)

    @property
    def time(self) -> FloatArray:
        """Sample times t [s] of one record (t = 0 at the start of the burst)."""
        return np.arange(self.n_samples) / self.sampling_rate

    def transfer(self, r: ArrayLike, amplitude: ArrayLike | None = None) -> NDArray:
        """Ẑ(r, ω) on the band: (n_r, n_band) per reflector, or Σ amplitude·Ẑ if given (n_band,).

        The phases 2·k_m(ω)·r are evaluated in float32 (error < 10⁻³ rad up to r = 10 m),
        which makes cos/sin vectorise; the sum is formed in float64.
        """
        rr = np.atleast_1d(np.asarray(r, dtype=float))
        if np.any(~np.isfinite(rr)) or np.any(rr <= 0.0):
            raise ConfigError("reflector distance r: must be positive and finite")
        weight = np.exp(-2.0 * NEPER_PER_DB * self.attenuation_db_per_m * rr) / np.sqrt(2.0 * rr)
        if amplitude is not None:
            weight = weight * np.asarray(amplitude, dtype=float)
        re: NDArray | float = 0.0
        im: NDArray | float = 0.0
        for name, w in self.mode_weights:
            if w == 0.0:
                continue
            phase = (2.0 * rr[:, None] * self.wavenumber[name][None, :]).astype(np.float32)
            cos, sin = np.cos(phase), np.sin(phase)
            if amplitude is None:
                re = re + w * weight[:, None] * cos
                im = im - w * weight[:, None] * sin
            else:
                re = re + w * (weight @ cos)
                im = im - w * (weight @ sin)
        return (np.asarray(re, dtype=float) + 1j * np.asarray(im, dtype=float)) * self.spectrum

    def to_time(self, spectrum_band: NDArray) -> FloatArray:
        """Inverse real FFT of a band spectrum (…, n_band) → (…, n_samples) time signals."""
        full = np.zeros(spectrum_band.shape[:-1] + (self.n_fft // 2 + 1,), dtype=complex)
        full[..., self.band] = spectrum_band
        return irfft(full, self.n_fft, axis=-1)[..., : self.n_samples]

    def signal(self, r: ArrayLike) -> FloatArray:
        """ẑ(r, t): (n_r, n_samples) expected signals for reflectors at distances r."""
        return self.to_time(self.transfer(r))

    def dictionary(self, r_grid: ArrayLike) -> FloatArray:
        """Unit-norm rows ẑ(r, t)/‖ẑ(r, ·)‖ over an r grid: the atoms of eq. 3.1."""
        atoms = self.signal(r_grid)
        norms = np.linalg.norm(atoms, axis=1)
        if np.any(norms <= 0.0):
            bad = np.atleast_1d(np.asarray(r_grid, dtype=float))[norms <= 0.0][0]
            raise ConfigError(f"r grid: the echo from r = {bad:g} m falls outside the record "
                              f"({self.n_samples / self.sampling_rate:g} s)")
        return atoms / norms[:, None]


def config_params(cfg: Config, section: str = "sensing") -> PropagationParams:
    """The parameters of [propagation] (section "sensing") or of the simulated truth
    ("simulation"); a thickness of None is the stated plate.thickness."""
    p = cfg.propagation if section == "sensing" else cfg.simulation
    return PropagationParams(p.velocity_scale,
                             cfg.plate.thickness if p.thickness is None else p.thickness,
                             p.transducer_center_shift, p.transducer_bandwidth,
                             p.attenuation_db_per_m)


#: models kept by `_cached_model` (a calibration makes a new one per recording)
MODELS_KEPT = 16
_MODELS: OrderedDict[tuple, PropagationModel] = OrderedDict()


def _cached_model(material: Material, fs: float, n: int, fc: float, cycles: int,
                  weights: tuple[tuple[str, float], ...],
                  params: PropagationParams) -> PropagationModel:
    key = (material, fs, n, fc, cycles, weights, params)
    if key in _MODELS:
        _MODELS.move_to_end(key)
        return _MODELS[key]
    _MODELS[key] = PropagationModel(
        material, params.thickness, fs, n, tone_burst(fc, cycles, fs), weights,
        params.velocity_scale, fc, params.transducer_center_shift, params.transducer_bandwidth,
        params.attenuation_db_per_m)
    while len(_MODELS) > MODELS_KEPT:
        _MODELS.popitem(last=False)
    return _MODELS[key]
