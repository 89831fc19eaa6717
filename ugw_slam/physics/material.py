"""Isotropic elastic plate material: bulk, plate and Rayleigh wave velocities.

A material is given by Young's modulus E, Poisson's ratio ν and density ρ, or equivalently by
the bulk velocities (c_L, c_T) and ρ. Closed forms:

    c_L = √(E(1−ν) / (ρ(1+ν)(1−2ν)))     longitudinal (P) wave
    c_T = √(E / (2ρ(1+ν)))               transverse (S) wave
    c_P = √(E / (ρ(1−ν²)))               plate (low-frequency S0) velocity
    c_R: root of (2 − ξ²)² = 4 √(1 − ξ²κ²) √(1 − ξ²),  ξ = c_R/c_T, κ = c_T/c_L  (Rayleigh)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from scipy.optimize import brentq

from ugw_slam.core.errors import ConfigError

if TYPE_CHECKING:
    from ugw_slam.core.config import MaterialConfig


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material (SI units: Pa, -, kg/m³)."""

    youngs_modulus: float
    poisson_ratio: float
    density: float

    def __post_init__(self) -> None:
        for name, value in (("youngs_modulus", self.youngs_modulus),
                            ("density", self.density)):
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"material.{name}: must be positive and finite, got {value!r}")
        if not (math.isfinite(self.poisson_ratio) and 0.0 <= self.poisson_ratio < 0.5):
            raise ConfigError(f"material.poisson_ratio: must be in [0, 0.5), "
                              f"got {self.poisson_ratio!r}")

    @classmethod
    def from_velocities(cls, c_l: float, c_t: float, density: float) -> Material:
        """Material from bulk velocities: ν = (c_L² − 2c_T²) / (2(c_L² − c_T²)), E = 2ρc_T²(1+ν)."""
        if not (math.isfinite(c_l) and math.isfinite(c_t) and c_t > 0.0):
            raise ConfigError(f"material velocities must be positive and finite, "
                              f"got c_L={c_l!r}, c_T={c_t!r}")
        if not c_l > math.sqrt(2.0) * c_t:
            raise ConfigError(f"material: need c_L > √2·c_T for 0 ≤ ν < 0.5, "
                              f"got c_L={c_l:g}, c_T={c_t:g}")
        nu = (c_l**2 - 2.0 * c_t**2) / (2.0 * (c_l**2 - c_t**2))
        return cls(2.0 * density * c_t**2 * (1.0 + nu), nu, density)

    @classmethod
    def from_config(cls, cfg: MaterialConfig) -> Material:
        """From the [material] section; the bulk velocities win when both are set."""
        if cfg.longitudinal_velocity is not None and cfg.transverse_velocity is not None:
            return cls.from_velocities(cfg.longitudinal_velocity, cfg.transverse_velocity,
                                       cfg.density)
        if (cfg.longitudinal_velocity is None) != (cfg.transverse_velocity is None):
            raise ConfigError("material: set both longitudinal_velocity and "
                              "transverse_velocity, or neither")
        return cls(cfg.youngs_modulus, cfg.poisson_ratio, cfg.density)

    @property
    def longitudinal_velocity(self) -> float:
        """c_L [m/s]."""
        e, nu, rho = self.youngs_modulus, self.poisson_ratio, self.density
        return math.sqrt(e * (1.0 - nu) / (rho * (1.0 + nu) * (1.0 - 2.0 * nu)))

    @property
    def transverse_velocity(self) -> float:
        """c_T [m/s]."""
        return math.sqrt(self.youngs_modulus / (2.0 * self.density * (1.0 + self.poisson_ratio)))

    @property
    def plate_velocity(self) -> float:
        """c_P = √(E/(ρ(1−ν²))) [m/s], the S0 limit at low frequency-thickness."""
        return math.sqrt(self.youngs_modulus / (self.density * (1.0 - self.poisson_ratio**2)))

    @property
    def bending_stiffness_per_mass(self) -> float:
        """D/(ρd³) = E/(12ρ(1−ν²)) [m²/s²]; Kirchhoff A0: c = (ω² d² D/(ρd³))^(1/4)."""
        return self.plate_velocity**2 / 12.0

    @property
    def rayleigh_velocity(self) -> float:
        """c_R [m/s], the root of the Rayleigh equation below c_T."""
        kappa2 = (self.transverse_velocity / self.longitudinal_velocity) ** 2

        def rayleigh(xi: float) -> float:
            x2 = xi * xi
            return (2.0 - x2) ** 2 - 4.0 * math.sqrt(1.0 - x2 * kappa2) * math.sqrt(1.0 - x2)

        return self.transverse_velocity * brentq(rayleigh, 0.5, 1.0 - 1e-12, xtol=1e-14)


#: Structural steel, the thesis' plate material (E = 210 GPa, ν = 0.30, ρ = 7850 kg/m³).
STEEL = Material(210e9, 0.30, 7850.0)
