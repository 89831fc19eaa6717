"""Pulse-echo simulator: the raw record z(t) a co-located transducer pair receives on a plate.

The plate is any convex polygon (a rotated, offset rectangle in practice). Echo paths come
from image sources of the sensor position p, first and second order (`echoes`); every path
is a reflector at distance r = |p − image|/2 in the true propagation model
(`ugw_slam.physics.propagation`: A0 + S0 with the true mode weights and, for a model
mismatch, the [simulation] velocity scale, thickness, transducer response and attenuation),
summed in the frequency domain with reflection coefficient 1.
`PulseEchoSimulator.measure` adds the direct crosstalk, white noise at a given SNR and,
with given probabilities, a spurious or a dropped echo.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import irfft, rfft

from ugw_slam.core.errors import ConfigError, GeometryError
from ugw_slam.core.geometry import Plate, as_points
from ugw_slam.physics.propagation import PropagationModel

if TYPE_CHECKING:
    from ugw_slam.core.config import Config

FloatArray = NDArray[np.float64]
_TOL = 1e-7


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


class PulseEchoSimulator:
    """Synthetic pulse-echo records for a sensor anywhere on `plate` (see module docstring)."""

    def __init__(self, plate: Plate, model: PropagationModel, *, snr_db: float = 20.0,
                 second_order: bool = True, crosstalk: bool = True,
                 crosstalk_amplitude: float = 10.0, crosstalk_ringdown: float = 15e-6,
                 outlier_rate: float = 0.0, dropout_rate: float = 0.0) -> None:
        for name, rate in (("outlier_rate", outlier_rate), ("dropout_rate", dropout_rate)):
            if not 0.0 <= rate <= 1.0:
                raise ConfigError(f"simulation.{name}: must be in [0, 1], got {rate!r}")
        self.plate = plate
        self.model = model
        self.snr_db = float(snr_db)
        self.second_order = bool(second_order)
        self.outlier_rate = float(outlier_rate)
        self.dropout_rate = float(dropout_rate)
        self.crosstalk_amplitude = float(crosstalk_amplitude) if crosstalk else 0.0
        # Unit-peak crosstalk waveform: the burst through the transducer's ring-down.
        omega = 2.0 * np.pi * np.fft.rfftfreq(model.n_fft, 1.0 / model.sampling_rate)
        xt = irfft(rfft(model.excitation, model.n_fft) * model.response(omega / (2.0 * np.pi))
                   / (1.0 + 1j * omega * crosstalk_ringdown), model.n_fft)[: model.n_samples]
        self._crosstalk = xt / np.abs(xt).max()
        # Peak of a unit-amplitude echo against r, for the SNR and crosstalk references.
        self._peak_r = np.geomspace(0.005, 2.0 * model.n_samples / model.sampling_rate
                                    * model.material.plate_velocity, 160)
        self._peak = np.abs(model.signal(self._peak_r)).max(axis=1)
        r, theta = plate.lines
        self._r, self._n = r, np.stack([np.cos(theta), np.sin(theta)], axis=1)
        self._c0 = plate.corners
        self._edge = np.roll(plate.corners, -1, axis=0) - plate.corners
        self._k = np.arange(len(r))
        i, j = np.meshgrid(self._k, self._k, indexing="ij")
        self._pairs = (i[i != j], j[i != j])

    @classmethod
    def from_config(cls, cfg: Config, plate: Plate | None = None) -> PulseEchoSimulator:
        """Simulator of the [simulation] section; plate defaults to [plate] (world frame)."""
        if plate is None:
            p = cfg.plate
            plate = Plate.rectangle(p.width, p.height, np.deg2rad(p.angle_deg), (p.x0, p.y0))
        s = cfg.simulation
        return cls(plate, PropagationModel.from_config(cfg, weights="simulation"),
                   snr_db=s.snr_db, second_order=s.second_order, crosstalk=s.crosstalk,
                   crosstalk_amplitude=s.crosstalk_amplitude,
                   crosstalk_ringdown=s.crosstalk_ringdown, outlier_rate=s.outlier_rate,
                   dropout_rate=s.dropout_rate)

    # -- geometry ---------------------------------------------------------------------
    def nearest_edge_distance(self, sensor_xy: ArrayLike) -> float:
        """True distance from the sensor to the nearest edge line [m] (the ideal d*)."""
        return float(self.plate.signed_distance(sensor_xy)[0])

    def _on_segment(self, q: FloatArray, k: NDArray) -> NDArray[np.bool_]:
        e = self._edge[k]
        t = _dot(q - self._c0[k], e) / _dot(e, e)
        return (t >= -_TOL) & (t <= 1.0 + _TOL)

    def echoes(self, sensor_xy: ArrayLike) -> tuple[FloatArray, NDArray[np.int_]]:
        """Reflector distances r [m] of all echo paths and their order (1 or 2).

        First order: the mirror image of p in every edge line, where the perpendicular foot
        lies on the edge segment; round trip 2·d_k, i.e. reflector distance r = d_k. Second
        order: the image of a first-order image in another edge, kept when the unfolded ray
        hits both edge segments (corner double bounces, r = distance to the corner for a
        right angle, where both bounce orders give one image; opposite edges, r = the
        plate's width, one image per order). Coincident images are counted once.
        """
        p = as_points(sensor_xy, "sensor_xy")
        if p.shape[0] != 1:
            raise GeometryError(f"sensor_xy: expected one position, got {p.shape[0]}")
        p = p[0]
        n, r = self._n, self._r
        d = r - n @ p
        if np.any(d < 0.0):
            raise GeometryError(f"sensor {p.tolist()} is not inside the plate")
        ok1 = self._on_segment(p + d[:, None] * n, self._k)
        dist, order = [d[ok1]], [np.ones(int(ok1.sum()), dtype=int)]
        if self.second_order:
            i, j = self._pairs
            p_i = p + 2.0 * d[i, None] * n[i]                # image in edge i
            d_ij = r[j] - _dot(p_i, n[j])
            p_ij = p_i + 2.0 * d_ij[:, None] * n[j]          # its image in edge j
            ray = p - p_ij                                   # unfolded last leg, image → p
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (r[j] - _dot(p_ij, n[j])) / _dot(ray, n[j])
                q_j = p_ij + s[:, None] * ray                # second bounce point
                leg = q_j - p_i
                u = (r[i] - _dot(p_i, n[i])) / _dot(leg, n[i])
                q_i = p_i + u[:, None] * leg                 # first bounce point
            valid = ((d_ij > 0.0) & (s >= -_TOL) & (s <= 1 + _TOL) & (u >= -_TOL)
                     & (u <= 1 + _TOL))
            valid &= self._on_segment(np.nan_to_num(q_j), j) & self._on_segment(
                np.nan_to_num(q_i), i)
            images = p_ij[valid]
            gap = np.abs(images[:, None, :] - images[None, :, :]).max(axis=2)
            unique = ~np.triu(gap < 1e-9, 1).any(axis=0)     # coincident images once
            dist.append(0.5 * np.hypot(*(images[unique] - p).T))
            order.append(np.full(int(unique.sum()), 2))
        r, order = np.concatenate(dist), np.concatenate(order)
        keep = r > 1e-6                      # a sensor on an edge: that echo is at t = 0
        return r[keep], order[keep]

    # -- signal -----------------------------------------------------------------------
    def echo_peak(self, r: ArrayLike) -> FloatArray:
        """Peak |ẑ(r, t)| of a unit-amplitude echo from distance r (interpolated)."""
        return np.interp(np.log(np.asarray(r, dtype=float)), np.log(self._peak_r), self._peak)

    def measure(self, sensor_xy: ArrayLike,
                rng: np.random.Generator | None = None) -> FloatArray:
        """Raw record z(t) (float64, `model.n_samples` at `model.sampling_rate`).

        Every echo path has reflection coefficient 1 (no mode conversion: a straight free
        edge at normal incidence keeps the mode's symmetry). The reference amplitude is the
        peak of the strongest single-path echo, the nearest edge's. Added to the echoes:
        the direct crosstalk (the burst through the transducer response and a first-order
        ring-down 1/(1 + iωτ),
        `crosstalk_amplitude` × the reference, from t = 0; the sensing pipeline removes it
        with a smooth window, which is what limits detection below ≈ 13-15 cm); white
        Gaussian noise with std = reference · 10^(−SNR/20); and, with the given
        probabilities, an outlier: a spurious echo (reflection coefficient 1, at a uniform
        30-90 % of the nearest distance) or a dropped echo (the nearest edge's own).
        With `rng=None` the record is noise-free and has no outliers.
        """
        r, order = self.echoes(sensor_xy)
        amplitude = np.ones_like(r)
        nearest = float(r[order == 1].min()) if np.any(order == 1) else float(r.min())
        u = rng.random(3) if rng is not None else np.ones(3)
        if u[0] < self.dropout_rate:
            amplitude[(order == 1) & np.isclose(r, nearest)] = 0.0
        if u[1] < self.outlier_rate:
            r = np.append(r, nearest * (0.3 + 0.6 * u[2]))
            amplitude = np.append(amplitude, 1.0)
        z = self.model.to_time(self.model.transfer(r, amplitude)[None, :])[0]
        reference = float(self.echo_peak(nearest))
        if self.crosstalk_amplitude > 0.0:
            z += self.crosstalk_amplitude * reference * self._crosstalk
        if rng is not None:
            z += rng.normal(0.0, reference * 10.0 ** (-self.snr_db / 20.0), z.shape)
        return z
