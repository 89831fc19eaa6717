"""Offline processing: simulate-dataset → process round trip, the shipped sample, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from explorer.cli.main import main
from ugw_slam.core.config import Config
from ugw_slam.core.errors import DatasetError, GeometryError, UgwError
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter, read_dataset
from ugw_slam.io.measurement import Measurement
from ugw_slam.offline import process_dataset
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.dataset import lawnmower_sensor_path, simulate_dataset

SAMPLE = Path(__file__).resolve().parents[1] / "datasets" / "sample_lawnmower" / \
    "sample_lawnmower.h5"
#: the done-means plate: 1.3 × 0.9 m, rotated 3°, 20 dB SNR, S0 on (Table 3.1 signal)
ROUND_TRIP = {"plate.width": 1.3, "plate.height": 0.9, "plate.angle_deg": 3.0,
              "plate.x0": 0.1, "plate.y0": 0.05, "simulation.snr_db": 20.0,
              "simulation.s0_weight": 0.2, "seed": 3}


@pytest.fixture(scope="module")
def round_trip(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Config]:
    """137 measurements along rows 25 cm apart, 5 % of the tracker poses missing."""
    cfg = Config().replace(**ROUND_TRIP, **{"simulation.tracker_dropout_rate": 0.05})
    path = tmp_path_factory.mktemp("offline") / "round_trip.h5"
    simulate_dataset(cfg, path, spacing=0.25)
    return path, cfg


def test_lawnmower_path_keeps_margin_and_step() -> None:
    path = lawnmower_sensor_path(1.3, 0.9, margin=0.2, spacing=0.25, step=0.02)
    xy = path[:, :2]
    assert xy[:, 0].min() >= 0.2 - 1e-9 and xy[:, 0].max() <= 1.1 + 1e-9
    assert xy[:, 1].min() >= 0.2 - 1e-9 and xy[:, 1].max() <= 0.7 + 1e-9
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert np.all(steps <= 0.02 + 1e-9) and np.median(steps) == pytest.approx(0.02, abs=1e-4)
    # heading along the first row is +x, along the second −x
    assert path[0, 2] == pytest.approx(0.0, abs=1e-9)
    assert abs(abs(path[len(path) // 2, 2]) - np.pi) < 1e-6
    with pytest.raises(GeometryError, match="no room"):
        lawnmower_sensor_path(0.3, 0.3, margin=0.2, spacing=0.15, step=0.02)


def test_round_trip_corners_within_1p5_cm(round_trip: tuple[Path, Config]) -> None:
    path, cfg = round_trip
    ds = read_dataset(path)
    result = process_dataset(ds, Config())  # the file alone tells the signal and material
    assert result.config.signal.sampling_rate == cfg.signal.sampling_rate
    missing = int(np.isnan(ds.pose).all(axis=1).sum())
    assert missing > 0 and result.n_skipped == missing
    assert result.n_measurements == len(ds) == result.n_processed + missing
    assert result.trajectory.shape == (len(ds) - missing, 3)
    np.testing.assert_array_equal(result.trajectory, ds.pose[result.rows])
    assert result.n_echoes_detected >= 0.95 * result.n_processed
    assert result.corner_error is not None and result.corner_error < 0.015


def test_batch_sensing_equals_single_records(round_trip: tuple[Path, Config]) -> None:
    ds = read_dataset(round_trip[0])
    pipeline = SensingPipeline.from_config(process_dataset(ds, Config()).config)
    batch = pipeline.process_batch(ds.signal[:20], ds.meta.sampling_rate)
    for row, obs in zip(ds.signal[:20], batch, strict=True):
        ref = pipeline.process(row, ds.meta.sampling_rate)
        np.testing.assert_allclose(obs.correlation, ref.correlation, atol=1e-6)
        assert obs.first_echo == pytest.approx(ref.first_echo, abs=1e-6)  # float32 sums


def test_dead_reckoning_without_drift_follows_the_path(tmp_path: Path) -> None:
    """Noise-free odometry and tracker: dead reckoning from the first tracker pose rebuilds
    the true path up to the odometry floors (0.1 mm, 0.01° per step)."""
    cfg = Config().replace(**ROUND_TRIP, **{
        "signal.sampling_rate": 5e5, "simulation.tracker_position_noise": 0.0,
        "simulation.tracker_yaw_noise_deg": 0.0, "backend.odometry_translation_noise": 0.0,
        "backend.odometry_rotation_noise_deg_per_m": 0.0, "backend.odometry_turn_noise": 0.0})
    path = tmp_path / "no_drift.h5"
    sim = simulate_dataset(cfg, path, spacing=0.25, step=0.05)
    result = process_dataset(path, cfg, backend="dead-reckoning")
    err = np.hypot(*(result.trajectory[:, :2] - sim.true_poses[:, :2]).T)
    assert err.max() < 0.01
    assert result.corner_error is not None and result.corner_error < 0.02


def test_ugw_process_on_shipped_sample(tmp_path: Path) -> None:
    out = tmp_path / "proc"
    assert main(["process", str(SAMPLE), "--out", str(out)]) == 0
    data = json.loads((out / "result.json").read_text())
    corners = np.array(data["plate_estimate"]["corners"])
    truth = np.array(data["plate_true"]["corners"])
    assert corners.shape == (4, 2) and truth.shape == (4, 2)
    assert data["n_measurements"] == 158 and data["n_processed"] == 153
    assert data["n_echoes_detected"] == 153
    assert data["corner_error_m"] < 0.01          # README: 0.15 cm
    assert len(data["trajectory"]["pose"]) == 153
    tum = np.loadtxt(out / "trajectory.tum")
    assert tum.shape == (153, 8)
    np.testing.assert_allclose(tum[:, 1:3], np.array(data["trajectory"]["pose"])[:, :2],
                               atol=1e-8)
    assert (out / "grid.png").stat().st_size > 0 and (out / "beamforming.png").exists()


def test_bad_dataset_path_is_one_line_error(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["process", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.count("\n") == 1 and "missing.h5" in err and "no such dataset file" in err


def test_simulate_dataset_out_must_be_a_directory(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["simulate-dataset", "--out", str(tmp_path / "run.h5")])
    assert rc == 1 and "--dataset" in capsys.readouterr().err
    assert not (tmp_path / "run.h5").exists()


def test_unknown_material_without_velocities(tmp_path: Path) -> None:
    meta = DatasetMeta(sampling_rate=5e5, center_frequency=1e5, cycles=2,
                       plate_thickness=0.006, material="unobtainium", sensor_offset=(0.0, 0.0))
    path = tmp_path / "m.h5"
    with DatasetWriter(path, meta, tone_burst(1e5, 2, 5e5)) as w:
        w.append(Measurement(0.0, np.random.default_rng(0).normal(size=800), np.zeros(3)))
    with pytest.raises(DatasetError, match="'material' = 'unobtainium'"):
        process_dataset(path)


def test_bad_record_names_its_row(tmp_path: Path) -> None:
    meta = DatasetMeta(sampling_rate=5e5, center_frequency=1e5, cycles=2,
                       plate_thickness=0.006, material="steel", sensor_offset=(0.0, 0.0))
    path = tmp_path / "bad.h5"
    rng = np.random.default_rng(1)
    with DatasetWriter(path, meta, tone_burst(1e5, 2, 5e5)) as w:
        for i in range(3):
            z = np.full(800, 0.5) if i == 2 else rng.normal(size=800)
            w.append(Measurement(float(i), z, np.array([0.5, 0.5, 0.0])))
    with pytest.raises(DatasetError, match=r"bad.h5: /measurements/signal: measurement 2: "
                                           r"signal: constant record"):
        process_dataset(path)


def test_explore_path_from_result_json(tmp_path: Path) -> None:
    """--path explore records the sensor path and plate of a `ugw explore` result.json."""
    plate = [[0.0, 0.0], [1.7, 0.0], [1.7, 1.0], [0.0, 1.0]]
    xy = [[0.2 + 0.02 * k, 0.2 + 0.01 * k] for k in range(12)] + [[0.42, 0.31]]
    run = tmp_path / "result.json"
    run.write_text(json.dumps({"plate_true": {"corners": plate},
                               "trace": {"sensor_xy": xy}}))
    cfg = Config().replace(**{"signal.sampling_rate": 5e5, "seed": 2})
    sim = simulate_dataset(cfg, tmp_path / "ex.h5", path="explore", explore_result=run)
    ds = read_dataset(tmp_path / "ex.h5")
    assert len(ds) == 13 and ds.meta.sensor_offset == (0.0, 0.0)
    np.testing.assert_allclose(sim.true_poses[:, :2], xy)
    np.testing.assert_allclose(sim.true_poses[:, 2], np.arctan2(0.01, 0.02))  # incl. the stop
    np.testing.assert_allclose(ds.ground_truth_corners, plate)
    assert np.all(np.abs(ds.pose[:, :2] - xy) < 5 * cfg.simulation.tracker_position_noise)
    with pytest.raises(UgwError, match="explore-result"):
        simulate_dataset(cfg, tmp_path / "no.h5", path="explore")


def test_process_does_not_estimate_the_distance_scale_again() -> None:
    """[propagation] online is for explore/live: `ugw process` estimated the model from the
    whole recording first, so a config with online = true processes the sample exactly as
    one without (before this the factor graph took κ as well: corners 0.70 against 0.13 cm)."""
    on = process_dataset(SAMPLE, Config().replace(**{"propagation.online": True}),
                         backend="factor-graph")
    off = process_dataset(SAMPLE, Config(), backend="factor-graph")
    np.testing.assert_array_equal(on.trajectory, off.trajectory)
    np.testing.assert_array_equal(on.estimate.plate.corners, off.estimate.plate.corners)
