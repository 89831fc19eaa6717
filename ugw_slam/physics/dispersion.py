"""Rayleigh–Lamb dispersion of the fundamental modes A0 and S0 of a free isotropic plate.

With half-thickness h, wavenumber k, p² = ω²/c_L² − k² and q² = ω²/c_T² − k², the
Rayleigh–Lamb equations tan(qh)/tan(ph) = −4k²pq/(q²−k²)² (symmetric) and
tan(qh)/tan(ph) = −(q²−k²)²/(4k²pq) (antisymmetric) are multiplied through so that no
tangent pole is left:

    S:  (q²−k²)² · sin(qh)/q · cos(ph) + 4k²p² · sin(ph)/p · cos(qh) = 0
    A:  (q²−k²)² · sin(ph)/p · cos(qh) + 4k²q² · sin(qh)/q · cos(ph) = 0

Both sides are real for real or imaginary p, q (sin(vh)/v → sinh(|v|h)/|v|, cos → cosh);
each term is divided by cosh(|p|h)·cosh(|q|h) and by k⁴ so nothing overflows. The phase
velocity of A0 is the only root below c_R, S0 the lowest symmetric root above c_R; the
group velocity is c_g = dω/dk = −(∂F/∂k)/(∂F/∂ω) along F(ω, k) = 0. `lamb_curves` gives k,
phase and group velocity of both modes against frequency [Hz]; `unit_curves` solves once at
unit thickness and scales onto any thickness and velocity scale (f·d similarity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from ugw_slam.core.errors import ConfigError
from ugw_slam.physics.material import Material

FloatArray = NDArray[np.float64]
MODES = ("A0", "S0")


@dataclass(frozen=True)
class DispersionCurves:
    """Wavenumber [rad/m], phase and group velocity [m/s] per mode against frequency [Hz]."""

    frequency: FloatArray
    wavenumber: dict[str, FloatArray]
    phase_velocity: dict[str, FloatArray]
    group_velocity: dict[str, FloatArray]


def _sin_over(v2: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """(sin(vh)/v, cos(vh)) for v² ≥ 0, (tanh(|v|h)/|v|, 1) for v² < 0 (cosh divided out)."""
    a = np.sqrt(np.abs(v2))
    real = v2 >= 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        s_real = h * np.sinc(a * h / np.pi)
        s_imag = np.where(a * h > 1e-12, np.tanh(a * h) / np.where(a > 0, a, 1.0), h)
    return np.where(real, s_real, s_imag), np.where(real, np.cos(a * h), 1.0)


def characteristic(mode: str, omega: ArrayLike, k: ArrayLike, material: Material,
                   half_thickness: float) -> FloatArray:
    """Pole-free, scaled Rayleigh–Lamb function F(ω, k) of `mode` ("A0"/"S0"); zero on the curve."""
    w = np.asarray(omega, dtype=float)
    kk = np.asarray(k, dtype=float)
    k2 = kk * kk
    p2 = (w / material.longitudinal_velocity) ** 2 - k2
    q2 = (w / material.transverse_velocity) ** 2 - k2
    sp, cp = _sin_over(p2, half_thickness)
    sq, cq = _sin_over(q2, half_thickness)
    a = (q2 / k2 - 1.0) ** 2
    if mode == "S0":
        return a * sq * cp + 4.0 * (p2 / k2) * sp * cq
    if mode == "A0":
        return a * sp * cq + 4.0 * (q2 / k2) * sq * cp
    raise ConfigError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")


def _velocity_bounds(mode: str, material: Material, omega: FloatArray,
                     half_thickness: float) -> tuple[FloatArray, FloatArray]:
    c_r = material.rayleigh_velocity
    if mode == "A0":
        # Kirchhoff flexural velocity (ω²·D/(ρd))^(1/4) is an upper bound of A0 as well.
        d = 2.0 * half_thickness
        c_k = (omega**2 * d**2 * material.bending_stiffness_per_mass) ** 0.25
        hi = np.minimum(c_k, c_r) * (1.0 - 1e-13)
        return 0.2 * hi, hi
    hi = np.full_like(omega, material.plate_velocity * (1.0 + 1e-9))
    return np.full_like(omega, c_r * (1.0 + 1e-13)), hi


def _phase_velocity(mode: str, material: Material, half_thickness: float,
                    omega: FloatArray) -> FloatArray:
    """Bracket the root on a velocity grid (dense next to c_R), then brentq per frequency.

    At each frequency the phase velocity of A0 is the only root below c_R (below the
    Kirchhoff velocity too), and S0 is the lowest symmetric root above c_R; the grid is
    dense next to c_R because both modes approach it exponentially at high f·d.
    """
    lo, hi = _velocity_bounds(mode, material, omega, half_thickness)
    u = np.unique(np.concatenate([np.geomspace(1e-13, 1.0, 240), np.linspace(0.0, 1.0, 600)]))
    if mode == "A0":   # grid dense near the top (c → c_R from below), scanned upward
        c = hi[:, None] - (hi - lo)[:, None] * u[::-1][None, :]
    else:              # grid dense near the bottom (c → c_R from above), scanned upward
        c = lo[:, None] + (hi - lo)[:, None] * u[None, :]
    f = characteristic(mode, omega[:, None], omega[:, None] / c, material, half_thickness)
    change = np.signbit(f[:, :-1]) != np.signbit(f[:, 1:])
    has = change.any(axis=1)
    if not np.all(has):
        bad = float(omega[~has][0] / (2 * np.pi))
        raise ConfigError(f"dispersion: no {mode} root found at {bad:g} Hz "
                          f"(frequency-thickness out of the solver's range?)")
    first = np.argmax(change, axis=1)
    rows = np.arange(len(omega))
    out = np.empty_like(omega)
    for i, (w, a, b) in enumerate(zip(omega, c[rows, first], c[rows, first + 1], strict=True)):
        out[i] = brentq(lambda cc, w=w: float(characteristic(mode, w, w / cc, material,
                                                              half_thickness)),
                        a, b, xtol=1e-12 * b, rtol=4 * np.finfo(float).eps)
    return out


def _group_velocity(mode: str, material: Material, half_thickness: float,
                    omega: FloatArray, k: FloatArray) -> FloatArray:
    """c_g = dω/dk = −(∂F/∂k)/(∂F/∂ω) on the curve F(ω, k) = 0 (implicit derivative, by
    central differences)."""
    eps, h = 1e-6, half_thickness
    f_w = (characteristic(mode, omega * (1 + eps), k, material, h)
           - characteristic(mode, omega * (1 - eps), k, material, h)) / (2 * eps * omega)
    f_k = (characteristic(mode, omega, k * (1 + eps), material, h)
           - characteristic(mode, omega, k * (1 - eps), material, h)) / (2 * eps * k)
    return -f_k / f_w


_CACHE: dict[tuple, DispersionCurves] = {}


def lamb_curves(material: Material, thickness: float, frequencies: ArrayLike) -> DispersionCurves:
    """A0 and S0 dispersion curves of a free plate (Rayleigh–Lamb), cached per input."""
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0.0):
        raise ConfigError("dispersion frequencies: need a non-empty 1-D array of positive, "
                          "finite values [Hz]")
    if not (np.isfinite(thickness) and thickness > 0.0):
        raise ConfigError(f"plate thickness: must be positive, got {thickness!r}")
    key = (material, float(thickness), f.tobytes())
    if key in _CACHE:
        return _CACHE[key]
    omega = 2.0 * np.pi * f
    h = 0.5 * float(thickness)
    wavenumber, phase, group = {}, {}, {}
    for mode in MODES:
        c = _phase_velocity(mode, material, h, omega)
        k = omega / c
        for arr in (c, k):
            arr.setflags(write=False)
        cg = _group_velocity(mode, material, h, omega, k)
        cg.setflags(write=False)
        wavenumber[mode], phase[mode], group[mode] = k, c, cg
    f = f.copy()
    f.setflags(write=False)
    curves = DispersionCurves(f, wavenumber, phase, group)
    _CACHE[key] = curves
    return curves


#: x = f·d range [Hz·m] of the unit curves at first (8.2 MHz·mm; doubled when a model needs more)
UNIT_FD_MAX = 8192.0
#: nodes of the unit curves, uniform in √(f·d) (phase error < 1 mrad over a 4 m round trip
#: against a direct solve up to 300 kHz at 6 mm; docs/decisions.md)
UNIT_NODES = 256


@dataclass(frozen=True, eq=False)
class UnitCurves:
    """A0/S0 of one material against x = f·d, to scale onto any thickness and velocity scale.

    The Rayleigh–Lamb equations depend on frequency and thickness only through f·d, so one
    solve at unit thickness gives every thickness: k(f; d) = K(f·d)/d with K = k·d, and
    c_g(f; d) = C_g(f·d). A uniform velocity scale v (every phase and group velocity × v,
    i.e. both bulk velocities and the thickness × v) gives k = K(f·d)/(d·v) and c_g =
    v·C_g(f·d). K and C_g are cubic splines against u = √x, in which K_A0 ∝ u and
    K_S0 ∝ u² near x = 0 (K(0) = 0, C_g,A0(0) = 0, C_g,S0(0) = c_P are added exactly).
    """

    material: Material
    fd_max: float
    _k: dict[str, CubicSpline]
    _cg: dict[str, CubicSpline]

    def _u(self, frequencies: ArrayLike, thickness: float) -> FloatArray:
        x = np.asarray(frequencies, dtype=float) * float(thickness)
        if np.any(x < 0.0) or np.any(x > self.fd_max * (1.0 + 1e-12)):
            raise ConfigError(f"dispersion: f·d up to {float(np.max(x)):g} Hz·m is outside the "
                              f"unit curves (0 to {self.fd_max:g})")
        return np.sqrt(x)

    def wavenumber(self, mode: str, frequencies: ArrayLike, thickness: float,
                   velocity_scale: float = 1.0) -> FloatArray:
        """k(f) = K(f·d)/(d·v) [rad/m]."""
        return self._k[mode](self._u(frequencies, thickness)) / (thickness * velocity_scale)

    def group_velocity(self, mode: str, frequencies: ArrayLike, thickness: float,
                       velocity_scale: float = 1.0) -> FloatArray:
        """c_g(f) = v·C_g(f·d) [m/s]."""
        return velocity_scale * self._cg[mode](self._u(frequencies, thickness))

    def phase_velocity(self, mode: str, frequencies: ArrayLike, thickness: float,
                       velocity_scale: float = 1.0) -> FloatArray:
        """c(f) = 2πf / k(f) [m/s] (f > 0)."""
        f = np.asarray(frequencies, dtype=float)
        return 2.0 * np.pi * f / self.wavenumber(mode, f, thickness, velocity_scale)


_UNIT: dict[Material, UnitCurves] = {}


def unit_curves(material: Material, fd_max: float = UNIT_FD_MAX) -> UnitCurves:
    """The material's `UnitCurves` covering f·d ≤ fd_max, cached (the range doubles until it
    covers fd_max, so a material is solved once or twice)."""
    have = _UNIT.get(material)
    if have is not None and have.fd_max >= fd_max:
        return have
    top = UNIT_FD_MAX if have is None else have.fd_max
    while top < fd_max:
        top *= 2.0
    u = np.linspace(0.0, np.sqrt(top), UNIT_NODES + 1)
    curves = lamb_curves(material, 1.0, u[1:] ** 2)
    k0 = {"A0": 0.0, "S0": 0.0}
    cg0 = {"A0": 0.0, "S0": material.plate_velocity}
    k = {m: CubicSpline(u, np.concatenate([[k0[m]], curves.wavenumber[m]])) for m in MODES}
    cg = {m: CubicSpline(u, np.concatenate([[cg0[m]], curves.group_velocity[m]]))
          for m in MODES}
    _UNIT[material] = UnitCurves(material, float(top), k, cg)
    return _UNIT[material]
