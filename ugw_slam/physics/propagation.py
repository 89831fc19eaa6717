"""Propagation model ẑ(r, t): the pulse-echo signal expected from a reflector at distance r.

Built in the frequency domain (section 3.1.1 and its reference [3]): the excitation spectrum
S(ω) travels the round trip 2r in every mode m with its own dispersive wavenumber k_m(ω),

    Ẑ(r, ω) = S(ω) · Σ_m w_m · exp(−i k_m(ω) · 2r) / √(2r),

(mode weights w_m, geometric spreading 1/√(2r) of a cylindrical wave) and ẑ(r, t) is its
inverse real FFT. The FFT is zero-padded to twice the record so that late dispersive tails
do not wrap around; only the band where |S| exceeds 10⁻³ of its peak is evaluated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import irfft, next_fast_len, rfft, rfftfreq
from scipy.interpolate import CubicSpline

from ugw_slam.core.errors import ConfigError
from ugw_slam.physics.dispersion import MODES, lamb_curves
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.physics.material import Material

if TYPE_CHECKING:
    from ugw_slam.core.config import Config

FloatArray = NDArray[np.float64]
BAND_THRESHOLD = 1e-3


@dataclass(frozen=True, eq=False)
class PropagationModel:
    """ẑ(r, t) for one plate, excitation and sampling; `mode_weights` maps "A0"/"S0" → w_m.

    `velocity_scale` multiplies every phase and group velocity (k_m → k_m / scale); the
    simulator uses it for model mismatch.
    """

    material: Material
    thickness: float
    sampling_rate: float
    n_samples: int
    excitation: FloatArray
    mode_weights: tuple[tuple[str, float], ...] = (("A0", 1.0), ("S0", 0.2))
    velocity_scale: float = 1.0
    n_fft: int = field(init=False)
    band: slice = field(init=False)
    frequency: FloatArray = field(init=False)      # band frequencies [Hz]
    spectrum: NDArray[np.complex128] = field(init=False)  # S(ω) on the band
    wavenumber: dict[str, FloatArray] = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_samples, int | np.integer) and self.n_samples >= 16):
            raise ConfigError(f"signal record: need at least 16 samples, got {self.n_samples!r}")
        for name, w in self.mode_weights:
            if name not in MODES or not (np.isfinite(w) and w >= 0.0):
                raise ConfigError(f"mode weight {name}={w!r}: modes are {MODES}, weights ≥ 0")
        if not (np.isfinite(self.velocity_scale) and self.velocity_scale > 0.0):
            raise ConfigError(f"velocity_scale: must be positive, got {self.velocity_scale!r}")
        n_fft = next_fast_len(2 * int(self.n_samples) + len(self.excitation), real=True)
        full = rfft(np.asarray(self.excitation, dtype=float), n_fft)
        freqs = rfftfreq(n_fft, 1.0 / self.sampling_rate)
        strong = np.flatnonzero((np.abs(full) >= BAND_THRESHOLD * np.abs(full).max())
                                & (freqs > 0.0))
        band = slice(int(strong[0]), int(strong[-1]) + 1)
        f_band = freqs[band]
        # Solve Rayleigh–Lamb on 256 frequencies and spline k onto the bins against √f, in
        # which both k_A0 ∝ √f and k_S0 ∝ f are smooth down to f → 0 (see docs/decisions.md).
        if len(f_band) <= 256:
            curves = lamb_curves(self.material, self.thickness, f_band)
            k = {m: curves.wavenumber[m] / self.velocity_scale for m in MODES}
        else:
            u = np.linspace(np.sqrt(f_band[0]), np.sqrt(f_band[-1]), 256)
            curves = lamb_curves(self.material, self.thickness, u**2)
            k = {m: CubicSpline(u, curves.wavenumber[m])(np.sqrt(f_band)) / self.velocity_scale
                 for m in MODES}
        for name, value in (("n_fft", n_fft), ("band", band), ("frequency", f_band),
                            ("spectrum", full[band]), ("wavenumber", k)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(cls, cfg: Config, *, weights: str = "sensing") -> PropagationModel:
        """Model of the [sensing] section (or the simulator's truth with weights="simulation")."""
        if weights not in ("sensing", "simulation"):
            raise ConfigError(f"weights: expected 'sensing' or 'simulation', got {weights!r}")
        section = cfg.sensing if weights == "sensing" else cfg.simulation
        scale = cfg.simulation.velocity_scale if weights == "simulation" else 1.0
        fs = cfg.signal.sampling_rate
        return _cached_model(Material.from_config(cfg.material), cfg.plate.thickness, fs,
                             int(round(cfg.signal.record_duration * fs)),
                             cfg.signal.center_frequency, cfg.signal.cycles,
                             (("A0", section.a0_weight), ("S0", section.s0_weight)), scale)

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
        weight = 1.0 / np.sqrt(2.0 * rr)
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


_MODELS: dict[tuple, PropagationModel] = {}


def _cached_model(material: Material, thickness: float, fs: float, n: int, fc: float,
                  cycles: int, weights: tuple[tuple[str, float], ...],
                  scale: float) -> PropagationModel:
    key = (material, thickness, fs, n, fc, cycles, weights, scale)
    if key not in _MODELS:
        _MODELS[key] = PropagationModel(material, thickness, fs, n, tone_burst(fc, cycles, fs),
                                        weights, scale)
    return _MODELS[key]
