"""Beamforming map L_T(r, θ) (eq. 3.4), accumulated one measurement at a time.

Each measurement i with sensor position p_i and envelope e_i(d) (eq. 3.2) votes for every
line (r, θ) at the distance d = r − p_i·n(θ) ≥ 0 from the sensor, n(θ) = (cos θ, sin θ)
being the outward normal (docs/dataset-format.md, "Frames and conventions"). Lines on the
far side of the sensor (d < 0) get nothing: an edge is always in front of the outward normal
seen from a point on the plate.
`BeamformingMap` stores L on a (θ, ρ) grid with r relative to the grid centre.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError, SignalError
from ugw_slam.core.geometry import as_points
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]


def theta_count(theta_step: float) -> int:
    """Number of θ rows over [0, 2π) for a step ≤ theta_step [rad], a multiple of 4."""
    if not (np.isfinite(theta_step) and 0 < theta_step <= np.pi / 2):
        raise GeometryError(f"beamforming theta_step must be in (0, π/2], got {theta_step}")
    return 4 * int(np.ceil((np.pi / 2) / theta_step - 1e-9))


class BeamformingMap:
    """Incremental beamforming map L_T(r, θ), eq. 3.4, on a (θ, ρ) grid.

    Storage. θ runs over [0, 2π) in ``n_theta`` steps (a multiple of 4, so the four sides
    θ0 + kπ/2 of a rectangle fall on grid rows). r is stored relative to a reference point c
    (the grid centre): row k, column i holds the line r = c·n(θ_k) + ρ_i with
    ρ_i = −R + i·Δr, R the radius of the mapped region around c. This keeps the r range
    independent of where the world origin is.

    Update. For one sensor the contribution to row k is the envelope shifted by
    (p − c)·n(θ_k), so each row receives one contiguous, sub-sample shifted copy of e: a
    per-θ shifted add of n_env samples (no scatter, no duplicate indices). The sub-sample
    shift is linear interpolation quantised to ``phases`` fractions of Δr (default 8,
    error ≤ Δr/16).
    """

    def __init__(self, center: ArrayLike, radius: float, *, theta_step: float,
                 r_step: float, max_range: float, phases: int = 8) -> None:
        c = as_points(center, "beamforming centre")[0]
        if not (np.isfinite(radius) and radius > 0):
            raise GeometryError(f"beamforming radius must be positive, got {radius}")
        if not (np.isfinite(r_step) and r_step > 0):
            raise GeometryError(f"beamforming r_step must be positive, got {r_step}")
        if not (np.isfinite(max_range) and max_range > 0):
            raise GeometryError(f"beamforming max_range must be positive, got {max_range}")
        self.center = c
        self.r_step = float(r_step)
        self.n_theta = theta_count(theta_step)
        self.theta = np.arange(self.n_theta) * (2.0 * np.pi / self.n_theta)
        self.normals = np.stack([np.cos(self.theta), np.sin(self.theta)], axis=1)
        n_half = int(np.ceil(radius / r_step))
        self.rho = (np.arange(2 * n_half + 1) - n_half) * self.r_step
        self._rho0 = float(self.rho[0])
        self.max_range = float(max_range)
        self.n_env = int(np.floor(max_range / r_step)) + 1  # envelope samples kept, r = 0..
        self.phases = int(phases)
        # storage is padded by one envelope length so no row shift needs clipping
        self._store = np.zeros((self.n_theta, self.rho.size + self.n_env + 2), np.float32)
        self._rows = list(self._store)
        self.count = 0
        self._env_r = np.arange(self.n_env) * self.r_step

    @classmethod
    def for_grid(cls, spec: GridSpec, *, theta_step: float, r_step: float,
                 max_range: float) -> BeamformingMap:
        """Map centred on the grid, covering every line that can cross it."""
        x0, x1, y0, y1 = spec.extent
        center = ((x0 + x1) / 2, (y0 + y1) / 2)
        radius = 0.5 * float(np.hypot(x1 - x0, y1 - y0)) + r_step
        return cls(center, radius, theta_step=theta_step, r_step=r_step, max_range=max_range)

    # -- the map --------------------------------------------------------------------
    @property
    def values(self) -> NDArray[np.float32]:
        """L_T as an (n_theta, n_rho) array (a view; row k ↔ θ_k, column i ↔ ρ_i)."""
        return self._store[:, : self.rho.size]

    @property
    def store(self) -> NDArray[np.float32]:
        """The padded storage (n_theta, n_rho + n_env + 2); columns ≥ n_rho are lines beyond
        the mapped region, kept so that no row shift needs clipping. Read-only use."""
        return self._store

    @property
    def offset(self) -> FloatArray:
        """c·n(θ_k): the world-frame r of row k is offset[k] + ρ."""
        return self.normals @ self.center

    def line_r(self) -> FloatArray:
        """World-frame r of every map cell, (n_theta, n_rho)."""
        return self.offset[:, None] + self.rho[None, :]

    def rho_index(self, r_world: ArrayLike) -> NDArray[np.intp]:
        """Per θ row, the smallest column whose line lies at r ≥ r_world[k] (n_theta,),
        clipped to [0, n_rho]; −inf gives 0."""
        rho = np.asarray(r_world, dtype=float) - self.offset
        idx = np.ceil((rho - self._rho0) / self.r_step - 1e-9)
        idx = np.where(np.isfinite(idx), idx, np.where(rho > 0, self.rho.size, 0))
        return np.clip(idx, 0, self.rho.size).astype(np.intp)

    def reset(self) -> None:
        self._store[:] = 0.0
        self.count = 0

    def cover(self, sensor_xy: ArrayLike, chunk: float = 0.0) -> bool:
        """Widen the mapped region (R, about the same centre) so that every line within
        max_range of the sensor lies in it, with `chunk` [m] to spare when it must grow;
        the votes so far keep their lines. True when it grew."""
        p = as_points(sensor_xy, "sensor position")[0]
        need = float(np.hypot(*(p - self.center))) + self.max_range + self.r_step
        n_half = (self.rho.size - 1) // 2
        if need <= n_half * self.r_step:
            return False
        k = int(np.ceil((need + chunk) / self.r_step)) - n_half
        store = np.zeros((self.n_theta, self._store.shape[1] + 2 * k), np.float32)
        store[:, k:k + self._store.shape[1]] = self._store
        self._store, self._rows = store, list(store)
        self.rho = (np.arange(2 * (n_half + k) + 1) - (n_half + k)) * self.r_step
        self._rho0 = float(self.rho[0])
        return True

    # -- eq. 3.4 ---------------------------------------------------------------------
    def resample(self, r_grid: ArrayLike, envelope: ArrayLike) -> NDArray[np.float32]:
        """Envelope on the map's range grid r = 0, Δr, …, max_range (0 outside r_grid)."""
        r = np.asarray(r_grid, dtype=float)
        e = np.asarray(envelope, dtype=float)
        if r.ndim != 1 or e.shape != r.shape or r.size < 2:
            raise SignalError(f"envelope: shape {e.shape} does not match r_grid {r.shape} "
                              "(need matching 1-D arrays of ≥ 2 samples)")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(e))):
            raise SignalError("envelope: r_grid or envelope contains NaN or inf")
        if np.any(np.diff(r) <= 0):
            raise SignalError("envelope: r_grid must be strictly increasing")
        if r.size == self.n_env and np.allclose(r, self._env_r, atol=1e-9):
            return e.astype(np.float32)
        return np.interp(self._env_r, r, e, left=0.0, right=0.0).astype(np.float32)

    def add(self, sensor_xy: ArrayLike, r_grid: ArrayLike, envelope: ArrayLike) -> None:
        """Add one measurement: L(r, θ) += e(r − p·n(θ)) where r − p·n(θ) ≥ 0 (eq. 3.4)."""
        p = as_points(sensor_xy, "sensor position")[0]
        e = self.resample(r_grid, envelope)
        q = self.phases
        n = self.n_env + 1
        g = np.arange(q, dtype=np.float32) / q
        padded = np.zeros(n, np.float32)
        shifted = np.zeros(n, np.float32)
        padded[:-1] = e
        shifted[1:] = e
        rows_by_phase = list(padded[None, :] * (1 - g)[:, None] + shifted[None, :] * g[:, None])
        # column of envelope sample j in row k: s_k + j with s_k = ((p−c)·n_k − ρ0)/Δr
        s = (self.normals @ (p - self.center) - self._rho0) / self.r_step
        if np.any(s < 0) or np.any(s > self.rho.size):
            raise GeometryError(f"sensor position ({p[0]:.3f}, {p[1]:.3f}) m lies outside "
                                "the beamforming map's region")
        m = np.floor(s)
        frac = np.rint((s - m) * q).astype(np.intp)
        m = m.astype(np.intp) + (frac == q)
        frac[frac == q] = 0
        add = np.add
        for row, a, f in zip(self._rows, m.tolist(), frac.tolist(), strict=True):
            view = row[a:a + n]
            add(view, rows_by_phase[f], out=view)
        self.count += 1

    def rebuild(self, sensor_xy: ArrayLike,
                envelopes: Sequence[tuple[ArrayLike, ArrayLike]]) -> None:
        """Recompute from stored (r_grid, envelope) pairs at revised positions (N, 2)."""
        p = as_points(sensor_xy, "sensor positions")
        if len(p) != len(envelopes):
            raise GeometryError(f"rebuild: {len(p)} positions but {len(envelopes)} envelopes")
        self.reset()
        for pk, (r, e) in zip(p, envelopes, strict=True):
            self.add(pk, r, e)
