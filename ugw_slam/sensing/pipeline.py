"""SensingPipeline: received signal z(t) → EchoObservation (z'(r), z(r), d*).

Steps (section 3.1.1 and 3.2.1): validate the record; remove the direct crosstalk near
t = 0 with a smooth window, as the lab did (this is what limits detection below ≈ 15 cm);
correlate with the propagation model over the r grid (eq. 3.1); take the Hilbert envelope
(eq. 3.2); decide "no echo" when the envelope never rises above `no_echo_sigma` times the
std that white noise alone gives z'(r) (1/√Σw², w the window); else run the first-echo
detector. `SensingPipeline.prepare` lists the signal checks.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import ConfigError, SignalError
from ugw_slam.physics.propagation import PropagationModel, config_params
from ugw_slam.sensing.detectors import DETECTOR_REGISTRY, FirstEchoDetector
from ugw_slam.sensing.echo import Correlator, crosstalk_window, envelope
from ugw_slam.sensing.observation import EchoObservation

if TYPE_CHECKING:
    from ugw_slam.core.config import Config

FloatArray = NDArray[np.float64]
CLIP_COUNT = 3


def r_grid_from_config(cfg: Config) -> FloatArray:
    """r grid (0, r_max] with step r_step / r_oversample [m]."""
    step = cfg.sensing.r_step / cfg.sensing.r_oversample
    n = int(np.floor(cfg.sensing.r_max / step + 1e-9))
    if n < 4:
        raise ConfigError(f"sensing.r_max={cfg.sensing.r_max:g}: need at least 4 grid steps "
                          f"of {step:g} m")
    return step * np.arange(1, n + 1)


#: echoes an observation keeps: d* and the next one, the most a backend hears
#: (ugw_slam.estimation.base.heard_echoes; docs/decisions.md)
ECHOES_KEPT = 2


@dataclass(eq=False)
class SensingPipeline:
    """Signal processing of one measurement; build it with `from_config` (cached)."""

    model: PropagationModel
    correlator: Correlator
    window: FloatArray
    detector: FirstEchoDetector
    no_echo_sigma: float = 5.0

    @classmethod
    def from_config(cls, cfg: Config, detector: str | None = None) -> SensingPipeline:
        """Pipeline for the [material], [plate].thickness, [signal], [sensing] and
        [propagation] sections (cached, the last `PIPELINES_KEPT`).

        `detector` overrides `sensing.detector` ("pursuit" or "prominence").
        """
        name = cfg.sensing.detector if detector is None else detector
        key = (cfg.material, config_params(cfg), cfg.signal, cfg.sensing, name)
        if key in _PIPELINES:
            _PIPELINES.move_to_end(key)
        else:
            model = PropagationModel.from_config(cfg)
            s = cfg.sensing
            window = crosstalk_window(model.n_samples, model.sampling_rate,
                                      s.crosstalk_window_start, s.crosstalk_window_end)
            blank = int(np.argmax(window > 0.0))       # leading samples the window zeroes
            correlator = _correlator(cfg, model, blank)
            _PIPELINES[key] = cls(model, correlator, window,
                                  make_detector(name, cfg, correlator), s.no_echo_sigma)
            _trim(_PIPELINES)
        return _PIPELINES[key]

    @property
    def r_grid(self) -> FloatArray:
        return self.correlator.r_grid

    @property
    def sampling_rate(self) -> float:
        return self.model.sampling_rate

    @property
    def n_samples(self) -> int:
        return self.model.n_samples

    def __post_init__(self) -> None:
        if not np.any(self.window > 0.0):
            raise ConfigError("sensing.crosstalk_window_start: the window removes the whole "
                              f"record ({self.n_samples / self.sampling_rate:g} s)")
        #: `no_echo_sigma` × the std of z'(r) for white noise after the window.
        self.noise_floor = self.no_echo_sigma / float(np.sqrt(np.sum(self.window**2)))
        # Samples the window passes unchanged (a tail slice for a crosstalk window).
        full = np.flatnonzero(self.window >= 1.0)
        contiguous = full.size > 0 and full[-1] - full[0] + 1 == full.size
        self._full = slice(int(full[0]), int(full[-1]) + 1) if contiguous else full

    def prepare(self, signal: ArrayLike, sampling_rate: float | None = None) -> FloatArray:
        """Validated, windowed record of `n_samples` (raises SignalError).

        Signal checks (each a `SignalError` naming the problem): not 1-D real numbers
        (complex, boolean, object, string and masked arrays are refused), empty, NaN/inf, a
        stated sampling rate that is not a number or differs from the pipeline's, fewer
        samples than one record (`signal.record_duration × signal.sampling_rate`), constant,
        or clipped (after the crosstalk window, three or more samples exactly at the largest
        magnitude, two of them adjacent; a clipped direct wave is harmless and accepted). A
        longer record is cut to one record. A record that is zero after the window is a
        documented "no echo" (`first_echo` None).
        """
        z = _validated(signal, self.n_samples, self.sampling_rate, sampling_rate)
        _check_clipping(z[self._full])
        return z * self.window

    def process(self, signal: ArrayLike, sampling_rate: float | None = None) -> EchoObservation:
        """z(t) → EchoObservation with z'(r) (eq. 3.1), z(r) (eq. 3.2) and d* or None."""
        corr = self.correlator.correlation(self.prepare(signal, sampling_rate))
        return self._observation(corr, envelope(corr))

    def process_batch(self, signals: ArrayLike, sampling_rate: float | None = None, *,
                      rows: Sequence[int] | None = None) -> list[EchoObservation]:
        """`process` for a stack of records (M, n): eq. 3.1 for all records is one matrix
        product and eq. 3.2 one Hilbert transform along r; the detector runs per record.
        A bad record raises SignalError naming its row (`rows[k]`, default k)."""
        records = []
        for k, signal in enumerate(signals):
            try:
                records.append(self.prepare(signal, sampling_rate))
            except SignalError as exc:
                row = k if rows is None else rows[k]
                raise SignalError(f"measurement {row}: {exc}") from None
        if not records:
            return []
        corr = self.correlator.correlation(np.stack(records))
        env = envelope(corr)
        return [self._observation(c, e) for c, e in zip(corr, env, strict=True)]

    def _observation(self, corr: FloatArray, env: FloatArray) -> EchoObservation:
        """The first echo d* (None below the no-echo floor) and the further echoes with z'(r)
        and z(r)."""
        floor = self.noise_floor
        found = () if env.max() < floor else self.detector.echoes(corr, env, floor,
                                                                  ECHOES_KEPT)
        if not found:
            return EchoObservation(self.r_grid, corr, env, None)
        return EchoObservation(self.r_grid, corr, env, found[0], tuple(found[1:]))


def make_detector(name: str, cfg: Config, correlator: Correlator) -> FirstEchoDetector:
    """The detector registered as `name` for this configuration and r grid (ConfigError
    naming sensing.detector and the known names otherwise)."""
    return DETECTOR_REGISTRY.get(name).factory.from_config(cfg, correlator)


#: the registered detector names (pursuit, prominence)
DETECTORS = DETECTOR_REGISTRY.names()
#: pipelines (and correlators) kept: a dictionary is megabytes, and a calibration makes a
#: new one per recording
PIPELINES_KEPT = 8
_PIPELINES: OrderedDict[tuple, SensingPipeline] = OrderedDict()
_CORRELATORS: OrderedDict[tuple, Correlator] = OrderedDict()


def _trim(cache: OrderedDict) -> None:
    while len(cache) > PIPELINES_KEPT:
        cache.popitem(last=False)


def _correlator(cfg: Config, model: PropagationModel, blank: int) -> Correlator:
    s = cfg.sensing
    key = (cfg.material, config_params(cfg), cfg.signal, s.a0_weight, s.s0_weight,
           s.r_max, s.r_step, s.r_oversample, blank)
    if key in _CORRELATORS:
        _CORRELATORS.move_to_end(key)
    else:
        r = r_grid_from_config(cfg)
        _CORRELATORS[key] = Correlator(r, model.dictionary(r), blank)
        _trim(_CORRELATORS)
    return _CORRELATORS[key]


def _validated(signal: ArrayLike, n_samples: int, fs: float,
               given_fs: float | None) -> FloatArray:
    if given_fs is not None:
        if isinstance(given_fs, bool) or not isinstance(given_fs, int | float | np.integer
                                                        | np.floating):
            raise SignalError(f"signal: sampling rate must be a number in Hz, got {given_fs!r}")
        if not np.isclose(given_fs, fs, rtol=1e-9, atol=0.0):
            raise SignalError(f"signal: sampled at {given_fs:g} Hz but the pipeline expects "
                              f"{fs:g} Hz (set signal.sampling_rate = {given_fs:g})")
    if np.ma.is_masked(signal):
        raise SignalError("signal: masked samples (fill or drop them first)")
    z = np.asarray(signal)
    if z.dtype.kind not in "iuf":
        raise SignalError(f"signal: expected real numbers, got dtype {z.dtype}")
    if z.ndim != 1:
        raise SignalError(f"signal: expected a 1-D record, got shape {z.shape}")
    if z.size == 0:
        raise SignalError("signal: empty record")
    z = z.astype(np.float64, copy=False)
    lo, hi = z.min(), z.max()           # NaN propagates into both, ±inf shows in one
    if not (np.isfinite(lo) and np.isfinite(hi)):
        bad = int(np.flatnonzero(~np.isfinite(z))[0])
        raise SignalError(f"signal: NaN or inf at sample {bad}")
    if z.size < n_samples:
        raise SignalError(f"signal: too short, {z.size} samples but one record is {n_samples} "
                          f"(record_duration × {fs:g} Hz; wrong sampling rate?)")
    if z.size > n_samples:
        z = z[:n_samples]
        lo, hi = z.min(), z.max()
    if lo == hi:
        raise SignalError(f"signal: constant record (every sample = {z[0]:g})")
    return z


def _check_clipping(z: FloatArray) -> None:
    """Clipped: ≥ CLIP_COUNT samples exactly at the largest magnitude, two of them adjacent."""
    if z.size == 0:
        return
    mag = np.abs(z)
    rail = mag.max()
    at_rail = mag >= rail * (1.0 - 1e-9)
    count = np.count_nonzero(at_rail)
    if rail > 0.0 and count >= CLIP_COUNT and np.any(at_rail[1:] & at_rail[:-1]):
        raise SignalError(f"signal: clipped ({count} samples at |z| = {rail:g}, "
                          "some consecutive)")
