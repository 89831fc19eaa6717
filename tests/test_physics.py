"""Material and Rayleigh–Lamb dispersion against closed forms and the README's sanity values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ugw_slam.core.config import Config, MaterialConfig
from ugw_slam.core.errors import ConfigError
from ugw_slam.physics.dispersion import characteristic, lamb_curves
from ugw_slam.physics.material import STEEL, Material


def test_bulk_and_plate_velocities_closed_forms() -> None:
    e, nu, rho = 210e9, 0.30, 7850.0
    assert STEEL.longitudinal_velocity == pytest.approx(
        math.sqrt(e * (1 - nu) / (rho * (1 + nu) * (1 - 2 * nu))), rel=1e-12)
    assert STEEL.transverse_velocity == pytest.approx(math.sqrt(e / (2 * rho * (1 + nu))))
    assert STEEL.plate_velocity == pytest.approx(5422.0, abs=1.0)
    # Viktorov's approximation c_R ≈ c_T (0.87 + 1.12ν)/(1 + ν) is good to ~0.5 %.
    approx = STEEL.transverse_velocity * (0.87 + 1.12 * nu) / (1 + nu)
    assert STEEL.rayleigh_velocity == pytest.approx(approx, rel=5e-3)
    assert STEEL.rayleigh_velocity == pytest.approx(2975.0, abs=1.0)


def test_from_velocities_round_trip_and_config() -> None:
    m = Material.from_velocities(STEEL.longitudinal_velocity, STEEL.transverse_velocity, 7850.0)
    assert m.youngs_modulus == pytest.approx(210e9, rel=1e-12)
    assert m.poisson_ratio == pytest.approx(0.30, rel=1e-12)
    cfg = MaterialConfig(longitudinal_velocity=6000.0, transverse_velocity=3200.0)
    from_cfg = Material.from_config(cfg)
    assert from_cfg.longitudinal_velocity == pytest.approx(6000.0)
    assert from_cfg.transverse_velocity == pytest.approx(3200.0)
    assert Material.from_config(Config().material) == STEEL


@pytest.mark.parametrize("c_l, c_t", [(3000.0, 3000.0), (4000.0, 3000.0), (float("nan"), 1.0)])
def test_bad_velocities_raise(c_l: float, c_t: float) -> None:
    with pytest.raises(ConfigError, match="material"):
        Material.from_velocities(c_l, c_t, 7850.0)


def test_only_one_velocity_in_config_raises() -> None:
    with pytest.raises(ConfigError, match="both"):
        Material.from_config(MaterialConfig(longitudinal_velocity=6000.0))


def test_s0_tends_to_plate_velocity_at_low_fd() -> None:
    c = lamb_curves(STEEL, 0.001, [10e3])          # f·d = 0.01 MHz·mm
    assert c.phase_velocity["S0"][0] == pytest.approx(STEEL.plate_velocity, rel=1e-3)
    assert c.group_velocity["S0"][0] == pytest.approx(STEEL.plate_velocity, rel=1e-3)


def test_a0_tends_to_kirchhoff_at_low_fd() -> None:
    d, f = 0.001, 10e3                              # f·d = 0.01 MHz·mm
    omega = 2 * math.pi * f
    kirchhoff = math.sqrt(omega * d * STEEL.plate_velocity / math.sqrt(12.0))
    c = lamb_curves(STEEL, d, [f])
    assert c.phase_velocity["A0"][0] == pytest.approx(kirchhoff, rel=0.02)
    # Kirchhoff group velocity is twice the phase velocity.
    assert c.group_velocity["A0"][0] == pytest.approx(2 * kirchhoff, rel=0.02)


def test_both_modes_tend_to_rayleigh_at_high_fd() -> None:
    c = lamb_curves(STEEL, 0.001, [10e6])           # f·d = 10 MHz·mm
    for mode in ("A0", "S0"):
        assert c.phase_velocity[mode][0] == pytest.approx(STEEL.rayleigh_velocity, rel=5e-3)
    assert c.phase_velocity["A0"][0] < STEEL.rayleigh_velocity < c.phase_velocity["S0"][0]


def test_sanity_values_6mm_100khz() -> None:
    c = lamb_curves(STEEL, 0.006, [100e3])
    assert c.phase_velocity["A0"][0] == pytest.approx(2017.0, rel=5e-3)
    assert c.group_velocity["A0"][0] == pytest.approx(3043.0, rel=5e-3)
    assert c.phase_velocity["S0"][0] == pytest.approx(5401.0, rel=5e-3)
    assert c.group_velocity["S0"][0] == pytest.approx(5357.0, rel=5e-3)


def test_roots_satisfy_the_pole_free_equations_and_curves_are_smooth() -> None:
    f = np.linspace(5e3, 400e3, 120)
    c = lamb_curves(STEEL, 0.006, f)
    for mode in ("A0", "S0"):
        k = c.wavenumber[mode]
        res = characteristic(mode, 2 * np.pi * f, k, STEEL, 0.003)
        off = characteristic(mode, 2 * np.pi * f, k * 1.01, STEEL, 0.003)
        assert np.all(np.abs(res) < 1e-6 * np.abs(off))
    assert np.all(np.diff(c.phase_velocity["A0"]) > 0)     # A0 speeds up with f
    assert np.all(np.diff(c.phase_velocity["S0"]) < 0)     # S0 slows down
    # Implicit-derivative group velocity agrees with a finite-difference dω/dk.
    k = c.wavenumber["A0"]
    fd = np.gradient(2 * np.pi * f, k)
    np.testing.assert_allclose(c.group_velocity["A0"][5:-5], fd[5:-5], rtol=2e-3)


def test_curves_are_cached() -> None:
    f = np.linspace(10e3, 200e3, 50)
    assert lamb_curves(STEEL, 0.006, f) is lamb_curves(STEEL, 0.006, f.copy())


@pytest.mark.parametrize("freqs", [[], [0.0], [-1.0], [np.nan]])
def test_bad_frequencies_raise(freqs: list[float]) -> None:
    with pytest.raises(ConfigError, match="frequencies"):
        lamb_curves(STEEL, 0.006, freqs)
