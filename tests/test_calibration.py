"""Propagation model with parameters, a simulator that disagrees with it, and its estimate
from the echoes (issue 17, offline): numbers against the simulated truth."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.fft import rfft, rfftfreq
from test_format_docs import RESULT_DOC, code_names, keys

from explorer.cli.main import main
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.estimation.calibration import a0_group_velocity, calibrate
from ugw_slam.estimation.propagation_fits import CalibrationError, fit_scale, fit_transducer
from ugw_slam.io.dataset import read_dataset
from ugw_slam.offline import process_dataset
from ugw_slam.physics.dispersion import lamb_curves, unit_curves
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.physics.material import STEEL, Material
from ugw_slam.physics.propagation import PropagationModel, transducer_response
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.dataset import simulate_dataset
from ugw_slam.simulation.simulator import PulseEchoSimulator

S = "simulation."


# -- the model -------------------------------------------------------------------------------
@pytest.mark.parametrize(("thickness", "scale"), [(0.005, 1.0), (0.007, 0.92), (0.006, 1.08)])
def test_unit_curves_are_the_rayleigh_lamb_solution_scaled(thickness: float,
                                                           scale: float) -> None:
    """f·d similarity: a uniform velocity scale v is the plate with both bulk velocities and
    the thickness × v; the unit curves give it without a new solve (relative error 1e-6)."""
    f = np.array([30e3, 100e3, 250e3])
    scaled = Material.from_velocities(scale * STEEL.longitudinal_velocity,
                                      scale * STEEL.transverse_velocity, STEEL.density)
    ref = lamb_curves(scaled, thickness * scale, f)
    curves = unit_curves(STEEL)
    for mode in ("A0", "S0"):
        np.testing.assert_allclose(curves.wavenumber(mode, f, thickness, scale),
                                   ref.wavenumber[mode], rtol=1e-6)
        np.testing.assert_allclose(curves.group_velocity(mode, f, thickness, scale),
                                   ref.group_velocity[mode], rtol=1e-5)


def test_a_new_model_needs_no_rayleigh_lamb_solve() -> None:
    """A model for new parameters is a spline evaluation and one FFT (a direct solve of 256
    frequencies took ≈ 300 ms on this machine)."""
    unit_curves(STEEL)
    burst = tone_burst(100e3, 2, 1.25e6)
    best = np.inf
    for k in range(5):
        t0 = time.perf_counter()
        PropagationModel(STEEL, 0.0051 + 1e-5 * k, 1.25e6, 2000, burst, velocity_scale=0.93,
                         center_frequency=100e3, transducer_center_shift=0.1,
                         transducer_bandwidth=0.6, attenuation_db_per_m=3.0)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.03


def test_transducer_response_is_half_at_the_band_edges() -> None:
    f_t, b = 90e3, 0.6
    h = transducer_response([f_t, f_t * (1 - b / 2), f_t * (1 + b / 2)], 100e3, -0.1, b)
    np.testing.assert_allclose(h, [1.0, 0.5, 0.5], rtol=1e-12)
    assert np.all(transducer_response([1e3, 1e6], 100e3, 0.3, None) == 1.0)


def test_attenuation_scales_the_echo_amplitude() -> None:
    """10^(−α·2r/20): 3 dB/m over a 2 × 0.5 m round trip is −3 dB of amplitude."""
    cfg = Config().replace(**{"sensing.s0_weight": 0.0})
    lossy = cfg.replace(**{"propagation.attenuation_db_per_m": 3.0})
    a = np.abs(PropagationModel.from_config(cfg).signal([0.5])).max()
    b = np.abs(PropagationModel.from_config(lossy).signal([0.5])).max()
    assert 20 * np.log10(b / a) == pytest.approx(-3.0, abs=1e-9)


# -- the simulator's truth -------------------------------------------------------------------
def test_simulated_truth_keys_reach_the_record() -> None:
    """[simulation] thickness and transducer shape the record: the echo of a 5 mm plate
    arrives at the 5 mm group velocity, a 90 kHz transducer moves the spectrum's peak."""
    cfg = Config().replace(**{S + "thickness": 0.005, S + "crosstalk": False,
                              S + "second_order": False, S + "s0_weight": 0.0,
                              S + "transducer_center_shift": -0.2,
                              S + "transducer_bandwidth": 0.5})
    plate = Plate.rectangle(3.0, 3.0)
    sim = PulseEchoSimulator.from_config(cfg, plate)
    z = sim.measure([1.5, 0.4])                         # nearest edge 0.4 m, others ≥ 1.5 m
    model = sim.model
    assert model.thickness == 0.005
    cg = lamb_curves(STEEL, 0.005, [80e3]).group_velocity["A0"][0]
    t = np.arange(len(z)) / model.sampling_rate
    early = t < 2 * 1.0 / cg
    peak_t = t[early][np.argmax(np.abs(z[early]))]
    assert peak_t == pytest.approx(2 * 0.4 / cg + 1e-5, rel=0.04)
    spec = np.abs(rfft(z[early], 1 << 14))
    f_peak = rfftfreq(1 << 14, 1 / model.sampling_rate)[np.argmax(spec)]
    assert f_peak == pytest.approx(80e3, rel=0.05)


def test_config_refuses_bad_propagation_keys(tmp_path: Path) -> None:
    for text, needle in (("[propagation]\nvelocity = 1.0\n", "propagation.velocity: unknown"),
                         ("[simulation]\nthickness = -0.006\n", "simulation.thickness: must "
                                                                 "be > 0"),
                         ("[propagation]\ntransducer_bandwidth = 0.0\n",
                          "propagation.transducer_bandwidth: must be >= 0.05")):
        path = tmp_path / "bad.toml"
        path.write_text(text)
        with pytest.raises(ConfigError, match="bad.toml") as err:
            Config.from_toml(path)
        assert needle in str(err.value)
    good = Config().replace(**{S + "thickness": 0.005, "propagation.velocity_scale": 0.9,
                               "propagation.transducer_bandwidth": 0.6})
    good.write(tmp_path / "good.toml")
    assert Config.from_toml(tmp_path / "good.toml") == good


# -- the fits --------------------------------------------------------------------------------
def _records(cfg: Config, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sim = PulseEchoSimulator.from_config(cfg)
    xy = np.column_stack([rng.uniform(0.25, 1.45, n), rng.uniform(0.25, 0.75, n)])
    return np.stack([sim.measure(p, rng) for p in xy]), xy


@pytest.mark.parametrize(("shift", "bandwidth"), [(-0.1, 0.6), (0.1, 0.6), (0.0, None)])
def test_fit_transducer_recovers_centre_and_bandwidth(shift: float,
                                                      bandwidth: float | None) -> None:
    cfg = Config().replace(**{S + "transducer_center_shift": shift,
                              S + "transducer_bandwidth": bandwidth})
    signals, _ = _records(cfg, 60, seed=1)
    pipe = SensingPipeline.from_config(Config())
    fit = fit_transducer(np.stack([pipe.prepare(z) for z in signals]), pipe.model)
    if bandwidth is None:
        assert fit.bandwidth is None and fit.center_shift == 0.0
        return
    assert fit.center_shift == pytest.approx(shift, abs=0.005)
    assert fit.bandwidth == pytest.approx(bandwidth, abs=0.02)
    assert fit.center_shift_sigma < 0.005 and fit.bandwidth_sigma < 0.02


def test_fit_scale_recovers_the_distance_scale_and_the_lines() -> None:
    """Echoes at d/k with 1 mm noise, a second echo per position and 10 % outliers."""
    rng = np.random.default_rng(4)
    plate = Plate.rectangle(1.7, 1.0, np.deg2rad(2.0), (0.05, 0.1))
    r, theta = plate.lines
    xy = Plate.rectangle(1.3, 0.6, np.deg2rad(2.0), (0.25, 0.3)).corners.mean(axis=0) + \
        rng.uniform(-1, 1, (200, 2)) * [0.6, 0.28]
    d = np.sort(plate.edge_distances(xy), axis=1)[:, :2]
    k = 0.93
    meas = d / k + rng.normal(0.0, 0.001, d.shape)
    bad = rng.random(d.shape) < 0.1
    meas[bad] *= rng.uniform(0.3, 0.9, int(bad.sum()))
    echoes = [tuple(row) for row in meas]
    theta0 = float(np.mod(theta[0], np.pi / 2))
    order = np.argsort(np.mod(theta - theta0 + 0.1, 2 * np.pi))   # sides θ0 + kπ/2
    fit = fit_scale(xy, echoes, theta0 + 0.02, r[order] + 0.03, min_echo=0.0)
    assert fit.scale == pytest.approx(k, abs=3 * fit.scale_sigma)
    # σ counts the outliers' robust cost, so it is conservative here
    assert abs(fit.scale - k) < 0.002 and fit.scale_sigma < 0.006
    est = Plate.from_lines(fit.r, fit.theta0 + np.arange(4) * np.pi / 2)
    err = min(np.abs(np.roll(est.corners, s, axis=0) - plate.corners).max() for s in range(4))
    assert err < 0.003


def test_fit_scale_leaves_out_the_corner_echoes() -> None:
    """Near a corner the next echo is often the corner's: its distance follows the motion
    more slowly than an edge's and, fitted as an edge, biases k (measured: +2 to +5 % on a
    0.8 × 0.6 m plate). Here every next echo within 5 cm of its corner distance is the
    corner's: fitted as an edge k came out 0.9467 for 0.95; left out, 0.9504."""
    rng = np.random.default_rng(11)
    plate = Plate.rectangle(0.8, 0.6)
    r, theta = plate.lines
    xy = rng.uniform([0.12, 0.12], [0.68, 0.48], (400, 2))
    d = np.sort(plate.edge_distances(xy), axis=1)[:, :2]
    corner = np.hypot(*(xy[:, None, :] - plate.corners[None]).transpose(2, 0, 1)).min(axis=1)
    from_corner = corner - d[:, 1] < 0.05
    d[from_corner, 1] = corner[from_corner]
    k = 0.95
    meas = d / k + rng.normal(0.0, 0.001, d.shape)
    theta0 = float(np.mod(theta[0], np.pi / 2))
    order = np.argsort(np.mod(theta - theta0 + 0.1, 2 * np.pi))   # sides θ0 + kπ/2
    fit = fit_scale(xy, [tuple(row) for row in meas], theta0, r[order] + 0.01, min_echo=0.0)
    assert abs(fit.scale - k) < 0.001
    left_out = 2 * len(xy) - len(fit.measured)
    assert 0.9 * from_corner.sum() <= left_out <= 1.1 * from_corner.sum()


def test_fit_scale_refuses_a_path_without_motion() -> None:
    xy = np.tile([[0.5, 0.4]], (40, 1))
    echoes = [(0.4, 0.5)] * 40
    with pytest.raises(CalibrationError, match="does not determine the distance scale"):
        fit_scale(xy, echoes, 0.0, np.array([1.2, 0.6, -0.0, -0.0]), min_echo=0.1)
    with pytest.raises(CalibrationError, match="only 0 echoes"):
        fit_scale(xy, [()] * 40, 0.0, np.zeros(4), min_echo=0.1)


# -- the whole estimate ----------------------------------------------------------------------
CASES = {
    "matched": {},
    "slow, thin": {S + "velocity_scale": 0.92, S + "thickness": 0.0052},
    "combined": {S + "velocity_scale": 1.06, S + "thickness": 0.0065,
                 S + "transducer_center_shift": 0.1, S + "transducer_bandwidth": 0.6,
                 S + "attenuation_db_per_m": 3.0},
}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Config]]:
    """Lawn-mower recordings (3 cm steps) on the default plate whose file states the
    nominal 6 mm steel plate while the truth is each case."""
    folder = tmp_path_factory.mktemp("calibration")
    out = {}
    for k, (name, truth) in enumerate(CASES.items()):
        cfg = Config().replace(**truth, seed=10 + k)
        path = folder / f"case{k}.h5"
        simulate_dataset(cfg, path, step=0.03)
        out[name] = (path, cfg)
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_process_estimates_the_model_and_the_plate(datasets: dict, case: str) -> None:
    path, truth_cfg = datasets[case]
    stated = process_dataset(path, calibrate=False)
    est = process_dataset(path)
    truth = float(PropagationModel.from_config(truth_cfg, weights="simulation")
                  .group_velocity("A0", 100e3))
    p = est.to_json()["propagation"]
    assert p["calibrated"] and p["skipped_because"] is None
    assert p["a0_group_velocity_m_s"] == pytest.approx(truth, rel=0.01)
    assert abs(p["a0_group_velocity_m_s"] - truth) < 4 * p["a0_group_velocity_sigma_m_s"]
    assert est.corner_error < (0.005 if case == "matched" else 0.015)
    if case == "matched":
        assert {"velocity", "thickness"} <= set(p["kept"])
        assert est.corner_error <= stated.corner_error + 1e-4
    else:
        assert stated.corner_error > 0.03            # the stated model is off ...
        assert est.corner_error < 0.2 * stated.corner_error   # ... the estimate is not
        true_t = truth_cfg.simulation.thickness
        assert p["thickness_m"] == pytest.approx(true_t, abs=max(0.0003,
                                                                 3 * p["thickness_sigma_m"]))
    if case == "combined":
        assert p["transducer_center_shift"] == pytest.approx(0.1, abs=0.01)
        assert p["transducer_bandwidth"] == pytest.approx(0.6, abs=0.03)
        assert p["attenuation_db_per_m"] == pytest.approx(3.0, abs=3 * (
            p["attenuation_sigma_db_per_m"] or 1.0))


def test_calibrate_cli_toml_repeats_the_processing(datasets: dict, tmp_path: Path) -> None:
    """`ugw calibrate` writes a [propagation] TOML that --config accepts; processing with it
    gives the plate of the default (estimating) processing."""
    path, _ = datasets["slow, thin"]
    assert main(["calibrate", str(path), "--out", str(tmp_path / "cal")]) == 0
    toml = tmp_path / "cal" / "calibration.toml"
    cfg = Config.from_toml(toml)
    assert cfg.propagation.calibrate is False and cfg.propagation.velocity_scale < 0.95
    result = json.loads((tmp_path / "cal" / "result.json").read_text(encoding="utf-8"))
    assert set(result["files"]) == {"config.toml", "calibration.toml", "calibration.png"}
    assert (tmp_path / "cal" / "calibration.png").stat().st_size > 10_000
    assert main(["process", str(path), "--config", str(toml), "--no-figures",
                 "--out", str(tmp_path / "p1")]) == 0
    assert main(["process", str(path), "--no-figures", "--out", str(tmp_path / "p2")]) == 0
    r1, r2 = (json.loads((tmp_path / d / "result.json").read_text(encoding="utf-8"))
              for d in ("p1", "p2"))
    assert r1["propagation"]["calibrated"] is False and r2["propagation"]["calibrated"]
    np.testing.assert_allclose(r1["plate_estimate"]["corners"], r2["plate_estimate"]["corners"],
                               atol=1e-9)
    # every key of both results is in docs/result-format.md
    names = code_names(RESULT_DOC.read_text(encoding="utf-8"))
    for data in (result, r2):
        missing = sorted(k for k in keys(data) if k.rsplit(".", 1)[-1] not in names)
        assert not missing, f"result.json keys not in {RESULT_DOC.name}: {missing}"


def test_no_calibrate_keeps_the_stated_model(datasets: dict, tmp_path: Path) -> None:
    path, _ = datasets["slow, thin"]
    assert main(["process", str(path), "--no-calibrate", "--no-figures",
                 "--out", str(tmp_path / "p")]) == 0
    result = json.loads((tmp_path / "p" / "result.json").read_text(encoding="utf-8"))
    p = result["propagation"]
    assert p["calibrated"] is False and p["velocity_scale"] == 1.0
    assert p["a0_group_velocity_m_s"] == pytest.approx(p["stated_a0_group_velocity_m_s"])
    assert Config.from_toml(tmp_path / "p" / "config.toml").propagation.calibrate is False


def test_too_few_records_or_no_tracker_pose(datasets: dict, tmp_path: Path) -> None:
    """A handful of records do not determine the model (`calibrate` raises); a run without
    tracker poses keeps the stated model and says why."""
    path, cfg = datasets["matched"]
    ds = read_dataset(path)
    xy = sensor_position(ds.pose, np.asarray(ds.meta.sensor_offset))
    with pytest.raises(CalibrationError, match="echoes beyond"):
        calibrate(Config(), ds.signal[:5], xy[:5])
    blind = tmp_path / "untracked.h5"
    simulate_dataset(cfg.replace(**{S + "tracker_dropout_rate": 1.0,
                                    S + "velocity_scale": 0.95}), blind, step=0.1)
    result = process_dataset(blind, backend="dead-reckoning")
    p = result.to_json()["propagation"]
    assert not p["calibrated"] and p["skipped_because"] == "no tracker pose"
    assert p["a0_group_velocity_m_s"] == pytest.approx(3043.2, abs=0.1)
    assert a0_group_velocity(Config()) == pytest.approx(3043.2, abs=0.1)
