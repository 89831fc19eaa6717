"""Correlation with the propagation model (eq. 3.1) and its Hilbert envelope (eq. 3.2).

    z'(r) = ⟨z, ẑ(r)⟩ / √(⟨z, z⟩⟨ẑ(r), ẑ(r)⟩)          (3.1)
    z(r)  = |z'(r) + j·H(z')(r)|                       (3.2)

The dictionary of unit-norm atoms ẑ(r)/‖ẑ(r)‖ is computed once per r grid, so eq. 3.1 for
all r is one dense matrix-vector product (float32: the dictionary stays cache-resident and
z'(r) is exact to ~10⁻⁶) followed by one division by ‖z‖.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import hilbert

from ugw_slam.errors import ConfigError

FloatArray = NDArray[np.float64]


def crosstalk_window(n_samples: int, sampling_rate: float, start: float,
                     end: float) -> FloatArray:
    """Smooth removal of the direct wave: 0 before `start`, raised-cosine ramp, 1 after `end`."""
    if not (sampling_rate > 0.0 and np.isfinite(sampling_rate)):
        raise ConfigError(f"signal.sampling_rate: must be positive and finite, got "
                          f"{sampling_rate!r}")
    if not (0.0 <= start <= end):
        raise ConfigError(f"sensing.crosstalk_window_start/end: need 0 ≤ start ≤ end, "
                          f"got {start!r}, {end!r}")
    t = np.arange(n_samples) / sampling_rate
    if end == start:
        return (t >= start).astype(float)
    u = np.clip((t - start) / (end - start), 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * u))


class Correlator:
    """Eq. 3.1 over a fixed r grid: z'(r) = D̂ z / ‖z‖ with D̂ the unit-norm dictionary."""

    def __init__(self, r_grid: FloatArray, atoms: FloatArray) -> None:
        atoms = np.asarray(atoms, dtype=float)
        if atoms.ndim != 2 or atoms.shape[0] != len(r_grid):
            raise ConfigError(f"dictionary: expected ({len(r_grid)}, n_samples) atoms, "
                              f"got {atoms.shape}")
        norms = np.linalg.norm(atoms, axis=1, keepdims=True)
        bad = np.flatnonzero(~(np.isfinite(norms[:, 0]) & (norms[:, 0] > 0.0)))
        if bad.size:
            raise ConfigError(f"dictionary: the model echo for r = {r_grid[bad[0]]:g} m is zero "
                              "or not finite (r beyond the record? check sensing.r_max and "
                              "signal.record_duration)")
        atoms = atoms / norms
        self.r_grid = np.array(r_grid, dtype=float)
        self.r_grid.setflags(write=False)   # shared by every EchoObservation of this grid
        self.n_samples = atoms.shape[1]
        self.atoms = np.ascontiguousarray(atoms, dtype=np.float32)
        self.gram = atoms @ atoms.T

    def correlation(self, signals: FloatArray) -> FloatArray:
        """z'(r) of eq. 3.1 for one record (n_samples,) or a stack (M, n_samples).

        Eq. 3.1 is scale-invariant; each record is scaled to unit peak first so that neither
        float32 nor ⟨z, z⟩ can overflow or underflow. A zero record gives zeros.
        """
        z = np.asarray(signals, dtype=float)
        peak = np.abs(z).max(axis=-1, keepdims=True)
        z = z / np.where(peak > 0.0, peak, 1.0)
        norm = np.sqrt(np.einsum("...i,...i->...", z, z))[..., None]
        # (n_r, n) @ (n,) is a matrix-vector product for one record, a matrix product for M
        corr = (self.atoms @ z.astype(np.float32).T).T.astype(np.float64)
        corr /= np.where(norm > 0.0, norm, 1.0)
        return corr


def envelope(correlation: FloatArray) -> FloatArray:
    """z(r) = |z'(r) + j·H(z')(r)| (eq. 3.2) along the last axis, capped at 1 like the
    coefficient it bounds."""
    return np.minimum(np.abs(hilbert(correlation, axis=-1)), 1.0)
