"""First-echo detectors: the distance d* to the nearest edge from z'(r) and z(r), or None.

Each detector also lists the echoes it accepts, nearest first (`echoes`, the `count`
nearest): the first is d*, the others are farther edges (or ghosts) that the factor-graph
backend may associate (backend.further_echoes).

Two variants behind one protocol:

- `ProminenceDetector` — Algorithm 3 of the thesis as written: all peaks of the envelope,
  their prominences, the k-th percentile p of those, the peaks with prominence ≥ p, and the
  nearest of them.
- `PursuitDetector` — matching pursuit over the dictionary with whole A0+S0 model echoes
  (its docstring gives the method).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.signal import find_peaks, peak_prominences

from ugw_slam.core.errors import ConfigError
from ugw_slam.core.registry import Registry

if TYPE_CHECKING:
    from ugw_slam.core.config import Config
    from ugw_slam.sensing.echo import Correlator

FloatArray = NDArray[np.float64]


class FirstEchoDetector(Protocol):
    """Turns z'(r) (eq. 3.1) and z(r) (eq. 3.2) on a fixed r grid into d* [m] or None."""

    name: str

    def detect(self, correlation: FloatArray, envelope: FloatArray,
               noise_floor: float) -> float | None:
        """d* [m], or None for "no echo".

        `noise_floor` is the level below which a peak may be noise alone: `no_echo_sigma`
        times the std that white noise gives z'(r) (see `SensingPipeline`).
        """
        ...

    def echoes(self, correlation: FloatArray, envelope: FloatArray, noise_floor: float,
               count: int | None = None) -> tuple[float, ...]:
        """The `count` nearest accepted echo distances [m] (all with None), nearest first (d*
        first; () for "no echo")."""
        ...


#: the first-echo detectors sensing.detector may name; each is built by
#: ``from_config(config, correlator)``
DETECTOR_REGISTRY: Registry[FirstEchoDetector] = Registry("detector", "sensing.detector")


def refine_peak(r_grid: FloatArray, values: FloatArray, i: int) -> float:
    """Sub-grid position of the peak at index i by a parabola through i−1, i, i+1."""
    if i <= 0 or i >= len(values) - 1:
        return float(r_grid[i])
    a, b, c = values[i - 1:i + 2].tolist()
    den = a - 2.0 * b + c
    shift = min(max(0.5 * (a - c) / den, -0.5), 0.5) if den < 0.0 else 0.0
    return float(r_grid[i]) + shift * float(r_grid[1] - r_grid[0])


def _percentile(values: FloatArray, k: float) -> float:
    """k-th percentile with linear interpolation (numpy's default method), for small arrays."""
    s = np.sort(values)
    pos = k / 100.0 * (len(s) - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return float(s[lo] + (pos - lo) * (s[hi] - s[lo]))


@DETECTOR_REGISTRY.register("pursuit")
class PursuitDetector:
    """Matching pursuit with whole A0+S0 model echoes.

    The received signal is a sum of model echoes, each with an A0 and an S0 part; the S0
    part of the nearest echo arrives early and makes a ghost peak at ≈ c_g(A0)/c_g(S0) ≈ 0.57
    of the true distance, and S0 parts of far edges can precede the nearest A0 echo. Pursuit
    explains the correlation one whole model echo (both modes) at a time: pick the atom of
    largest |z'|, remove its contribution from z'(r) with the precomputed Gram matrix
    G = D̂D̂ᵀ (z' ← z' − a·G[i]), repeat until the residual is below the noise floor. Selected
    atoms within `merge_distance` (1.5 cm, less than the A0 packet length of ≈ 3 cm in r) are
    one echo; d* is the nearest echo whose amplitude is at least `relative_threshold` of the
    strongest, located at the envelope peak next to it (parabolic sub-grid refinement).
    """

    name = "pursuit"

    @classmethod
    def from_config(cls, cfg: Config, correlator: Correlator) -> PursuitDetector:
        """The detector of sensing.pursuit_* on the correlator's r grid and Gram matrix."""
        return cls(correlator.r_grid, correlator.gram, cfg.sensing.pursuit_iterations,
                   cfg.sensing.pursuit_relative_threshold)

    def __init__(self, r_grid: FloatArray, gram: FloatArray, iterations: int = 8,
                 relative_threshold: float = 0.3, merge_distance: float = 0.015) -> None:
        r_grid = np.asarray(r_grid, dtype=float)
        if gram.shape != (len(r_grid), len(r_grid)):
            raise ConfigError(f"pursuit: Gram matrix must be {len(r_grid)}², got {gram.shape}")
        if not 0.0 < relative_threshold <= 1.0:
            raise ConfigError(f"sensing.pursuit_relative_threshold: must be in (0, 1], "
                              f"got {relative_threshold!r}")
        if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) \
                or iterations < 1:
            raise ConfigError(f"sensing.pursuit_iterations: must be an integer >= 1, "
                              f"got {iterations!r}")
        if not merge_distance >= 0.0:
            raise ConfigError(f"pursuit: merge_distance must be >= 0, got {merge_distance!r}")
        self.r_grid = r_grid
        self.gram = np.ascontiguousarray(gram)
        self.iterations = int(iterations)
        self.relative_threshold = float(relative_threshold)
        self.merge_distance = float(merge_distance)

    def select_atoms(self, correlation: FloatArray,
                     noise_floor: float) -> tuple[NDArray, FloatArray]:
        """Indices and amplitudes of the selected atoms, in order of selection."""
        residual = np.array(correlation, dtype=float)
        index, amplitude = [], []
        for _ in range(self.iterations):
            i = int(np.argmax(np.abs(residual)))
            a = residual[i]
            if abs(a) < noise_floor:
                break
            index.append(i)
            amplitude.append(a)
            residual -= a * self.gram[i]
        return np.asarray(index, dtype=int), np.asarray(amplitude, dtype=float)

    def detect(self, correlation: FloatArray, envelope: FloatArray,
               noise_floor: float) -> float | None:
        found = self.echoes(correlation, envelope, noise_floor, count=1)
        return found[0] if found else None

    def echoes(self, correlation: FloatArray, envelope: FloatArray, noise_floor: float,
               count: int | None = None) -> tuple[float, ...]:
        index, amplitude = self.select_atoms(correlation, noise_floor)
        if index.size == 0:
            return ()
        order = np.argsort(index)
        index, amplitude = index[order], amplitude[order]
        # Group atoms closer than merge_distance into one echo (energy-summed amplitude).
        r = self.r_grid[index]
        group = np.concatenate([[0], np.cumsum(np.diff(r) > self.merge_distance)])
        energy = np.bincount(group, weights=amplitude**2)
        found = []
        for g in np.flatnonzero(energy >= self.relative_threshold**2 * energy.max())[:count]:
            members = np.flatnonzero(group == g)
            i = int(index[members[np.argmax(np.abs(amplitude[members]))]])
            lo, hi = max(i - 2, 0), min(i + 3, len(envelope))
            j = lo + int(np.argmax(envelope[lo:hi]))
            found.append(refine_peak(self.r_grid, envelope, j))
        return tuple(found)


@DETECTOR_REGISTRY.register("prominence")
class ProminenceDetector:
    """Algorithm 3: the nearest envelope peak whose prominence reaches the k-th percentile."""

    name = "prominence"

    @classmethod
    def from_config(cls, cfg: Config, correlator: Correlator) -> ProminenceDetector:
        """The detector of sensing.prominence_percentile on the correlator's r grid."""
        return cls(correlator.r_grid, cfg.sensing.prominence_percentile)

    def __init__(self, r_grid: FloatArray, percentile: float = 80.0) -> None:
        if not 0.0 <= percentile <= 100.0:
            raise ConfigError(f"sensing.prominence_percentile: must be in [0, 100], "
                              f"got {percentile!r}")
        self.r_grid = np.asarray(r_grid, dtype=float)
        self.percentile = float(percentile)

    def detect(self, correlation: FloatArray, envelope: FloatArray,
               noise_floor: float) -> float | None:
        found = self.echoes(correlation, envelope, noise_floor, count=1)
        return found[0] if found else None

    def echoes(self, correlation: FloatArray, envelope: FloatArray, noise_floor: float,
               count: int | None = None) -> tuple[float, ...]:
        peaks, _ = find_peaks(envelope)
        if peaks.size == 0:
            return ()
        prominences = peak_prominences(envelope, peaks)[0]
        p = _percentile(prominences, self.percentile)
        # FindPeaks(z, p): the same peaks, kept where their prominence reaches p.
        kept = peaks[prominences >= p]
        return tuple(refine_peak(self.r_grid, envelope, int(i)) for i in kept[:count])
