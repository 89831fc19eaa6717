"""Correlation with the propagation model (eq. 3.1) and its Hilbert envelope (eq. 3.2).

    z'(r) = ⟨z, ẑ(r)⟩ / √(⟨z, z⟩⟨ẑ(r), ẑ(r)⟩)          (3.1)
    z(r)  = |z'(r) + j·H(z')(r)|                       (3.2)

The dictionary of unit-norm atoms ẑ(r)/‖ẑ(r)‖ is computed once per r grid, so eq. 3.1 for
all r is one dense float32 matrix-vector product with the unit-norm record z/‖z‖
(`Correlator`; float32: see docs/decisions.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.signal import hilbert

from ugw_slam.core.errors import ConfigError

FloatArray = NDArray[np.float64]
_TINY, _HUGE = 1e-200, 1e200    # ⟨z, z⟩ range in which z / ‖z‖ needs no prior scaling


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
    """Eq. 3.1 over a fixed r grid: z'(r) = D̂ z / ‖z‖ with D̂ the unit-norm dictionary.

    `blank` is the number of leading samples the crosstalk window zeroes: for a record that
    is zero there, those dictionary columns are skipped (exact; see docs/decisions.md); any
    other record uses the whole dictionary.
    """

    def __init__(self, r_grid: FloatArray, atoms: FloatArray, blank: int = 0) -> None:
        atoms = np.asarray(atoms, dtype=float)
        if atoms.ndim != 2 or atoms.shape[0] != len(r_grid):
            raise ConfigError(f"dictionary: expected ({len(r_grid)}, n_samples) atoms, "
                              f"got {atoms.shape}")
        if not 0 <= blank < atoms.shape[1]:
            raise ConfigError(f"dictionary: blank must be in [0, {atoms.shape[1]}), "
                              f"got {blank!r}")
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
        self.blank = int(blank)
        self.atoms = np.ascontiguousarray(atoms, dtype=np.float32)
        self.live_atoms = np.ascontiguousarray(self.atoms[:, self.blank:])
        self.gram = atoms @ atoms.T

    def correlation(self, signals: FloatArray) -> FloatArray:
        """z'(r) of eq. 3.1 for one record (n_samples,) or a stack (M, n_samples).

        Each record is scaled to unit norm, ‖z‖ = 1, before the float32 product, which then
        is eq. 3.1 itself. A stack (or a record whose ⟨z, z⟩ would overflow or underflow
        float64) is scaled to unit peak first. A zero record gives zeros.
        """
        z = np.asarray(signals, dtype=float)
        atoms = self.atoms
        if self.blank and not z[..., :self.blank].any():
            z, atoms = z[..., self.blank:], self.live_atoms
        if z.ndim == 1:
            with np.errstate(over="ignore", under="ignore"):
                energy = float(np.dot(z, z))
            if _TINY < energy < _HUGE:
                return (atoms @ (z * (1.0 / math.sqrt(energy))).astype(np.float32)).astype(
                    np.float64)
            z = z[None]
        peak = np.abs(z).max(axis=-1, keepdims=True)
        z = z / np.where(peak > 0.0, peak, 1.0)
        norm = np.sqrt(np.einsum("...i,...i->...", z, z))[..., None]
        unit = (z / np.where(norm > 0.0, norm, 1.0)).astype(np.float32)
        corr = (unit @ atoms.T).astype(np.float64)
        return corr[0] if np.ndim(signals) == 1 else corr


def envelope(correlation: FloatArray) -> FloatArray:
    """z(r) = |z'(r) + j·H(z')(r)| (eq. 3.2) along the last axis, capped at 1 like the
    coefficient it bounds."""
    return np.minimum(np.abs(hilbert(correlation, axis=-1)), 1.0)
