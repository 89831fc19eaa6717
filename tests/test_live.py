"""The live loop (`ugw live` / `ugw record`, explorer/live/) on the simulated adapters."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.cli.main import main
from explorer.cli.record import read_goals
from explorer.live import LiveAdapters, LiveRun, lab_adapters
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, DatasetError, HardwareError, UgwError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.evaluation.trajectory import max_corner_error
from ugw_slam.io.adapters.lab import LabSettings
from ugw_slam.io.adapters.simulated import (
    SimulatedAcquisition,
    SimulatedClock,
    SimulatedPoseSource,
    SimulatedRobot,
)
from ugw_slam.io.dataset import read_dataset
from ugw_slam.offline import process_dataset
from ugw_slam.simulation.simulator import PulseEchoSimulator

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
#: a short run: a few decimetres of exploration
SHORT = Config().replace(**{"explorer.max_distance": 0.3})


def _plate(corners: list | None) -> Plate:
    assert corners is not None
    return Plate(np.asarray(corners, dtype=float))


def test_live_all_simulated_explores_records_and_process_reproduces(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "explorer.cli.main", "live", "--out",
                           str(tmp_path)], capture_output=True, text=True, env=ENV, timeout=300)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads((tmp_path / "result.json").read_text())
    assert (tmp_path / "config.toml").exists() and list(tmp_path.glob("snapshot_step*.png"))
    ds = read_dataset(tmp_path / "dataset.h5")
    assert len(ds) == data["measurements_recorded"] == data["steps"]
    assert np.isfinite(ds.pose).all() and np.isnan(ds.odometry).all()
    assert np.all(np.diff(ds.time) > 0)
    np.testing.assert_allclose(ds.ground_truth_corners, data["plate_true"]["corners"])
    # the tracked sensor positions are within 4σ of the true ones (σ = 2 mm, 0.5°, offset 0)
    xy = sensor_position(ds.pose, ds.meta.sensor_offset)
    assert np.abs(xy - np.asarray(data["trace"]["sensor_xy"])).max() < 4 * 0.002
    live = _plate(data["plate_estimate"]["corners"])
    offline = process_dataset(ds, Config())
    # `ugw process` replays the loop's echo gate (ugw_slam.mapping.clearance.gate_echoes)
    diff = max_corner_error(offline.plate_estimate, live)
    loop_diff = max_corner_error(_plate(data["plate_estimate_loop"]["corners"]), live)
    print(f"coverage {data['coverage']:.3f}, distance {data['distance_m']:.2f} m, "
          f"{data['steps']} measurements, {offline.n_echoes_gated} echoes gated; corner "
          f"difference live vs process {diff * 1e3:.6f} mm (loop grid vs path grid "
          f"{loop_diff * 1e3:.3f} mm), wall {wall:.1f} s (run {data['wall_time_s']:.1f} s)")
    assert data["coverage"] >= 0.80
    assert data["stopped_because"] == "no_valid_frontier"
    assert diff <= 1e-3
    assert loop_diff <= 3e-3
    assert max_corner_error(live, _plate(data["plate_true"]["corners"])) < 0.01


def test_live_with_a_perfect_tracker_is_the_simulated_loop(tmp_path: Path) -> None:
    """Same decisions: with a noise-free tracker the twins reproduce `run_exploration`
    (the float32 record moves the first echoes by < 1 µm)."""
    from explorer.sim.run import run_exploration

    cfg = Config().replace(**{"plate.width": 0.8, "plate.height": 0.5,
                              "simulation.tracker_position_noise": 0.0,
                              "simulation.tracker_yaw_noise_deg": 0.0})
    sim = run_exploration(cfg)
    live = LiveRun(cfg, tmp_path / "d.h5").run().exploration
    assert live.steps == sim.steps and live.stopped_because == sim.stopped_because
    np.testing.assert_allclose(live.sensor_xy, sim.sensor_xy, atol=1e-9)
    np.testing.assert_allclose(live.coverage, sim.coverage, atol=1e-12)
    assert live.distance_m[-1] == pytest.approx(sim.distance_m[-1], abs=1e-9)


def _count_polls(monkeypatch: pytest.MonkeyPatch, interrupt_after: int) -> list[int]:
    """Make the simulated robot raise KeyboardInterrupt on poll `interrupt_after`; count
    stop() calls."""
    polls, stops = [0], []
    status, stop = SimulatedRobot.status, SimulatedRobot.stop

    def poll(self: SimulatedRobot):
        polls[0] += 1
        if polls[0] == interrupt_after:
            raise KeyboardInterrupt
        return status(self)

    def spy_stop(self: SimulatedRobot) -> None:
        stops.append(polls[0])
        stop(self)

    monkeypatch.setattr(SimulatedRobot, "status", poll)
    monkeypatch.setattr(SimulatedRobot, "stop", spy_stop)
    return stops


def test_ctrl_c_stops_robot_closes_dataset_and_writes_result(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    stops = _count_polls(monkeypatch, interrupt_after=40)
    assert main(["live", "--no-figures", "--out", str(tmp_path)]) == 130
    data = json.loads((tmp_path / "result.json").read_text())
    assert data["stopped_because"] == "interrupted"
    assert stops and stops[0] == 40  # stopped right at the interrupt
    ds = read_dataset(tmp_path / "dataset.h5")  # closed: no SWMR "open" flag left
    assert len(ds) == data["measurements_recorded"] == data["steps"] > 3
    out = capsys.readouterr().out
    assert f"stopped (interrupted) after {len(ds)} measurements" in out
    assert str(tmp_path / "dataset.h5") in out


class FlakyAcquisition:
    """Wraps an acquisition: acquisition number `at` and the `k - 1` attempts after it
    raise HardwareError (k = None: every attempt from `at` on)."""

    def __init__(self, inner, at: int, k: int | None) -> None:
        self.inner, self.at, self.k = inner, at, k
        self.calls = self.failed = 0

    def acquire(self):
        self.calls += 1
        if self.calls >= self.at and (self.k is None or self.failed < self.k):
            self.failed += 1
            raise HardwareError(f"Dev1: DAQ read timed out (fault {self.failed})")
        return self.inner.acquire()


@pytest.mark.parametrize("k", [1, 3])
def test_transient_daq_faults_are_retried_and_logged(tmp_path: Path, k: int) -> None:
    run = LiveRun(SHORT, tmp_path / "d.h5")
    run.adapters.acquisition = FlakyAcquisition(run.adapters.acquisition, at=5, k=k)
    result = run.run()
    assert result.stopped_because == "max_distance"
    assert len(result.acquisition_faults) == k
    assert "DAQ read timed out" in result.acquisition_faults[0]
    assert len(read_dataset(tmp_path / "d.h5")) == result.measurements \
        == result.exploration.steps


def test_persistent_daq_fault_stops_safely(tmp_path: Path) -> None:
    run = LiveRun(SHORT, tmp_path / "d.h5")
    run.adapters.acquisition = FlakyAcquisition(run.adapters.acquisition, at=5, k=None)
    stops = []
    robot = run.adapters.robot
    stop = robot.stop
    robot.stop = lambda: (stops.append(1), stop())[1]
    result = run.run()
    assert result.stopped_because == "acquisition_fault"
    assert len(result.acquisition_faults) == 4  # the first attempt and 3 retries
    assert stops and not run.writer._file  # robot stopped, file closed
    ds = read_dataset(tmp_path / "d.h5")
    assert len(ds) == result.measurements == 4
    assert result.to_json()["stop_detail"].startswith("attempt 4: Dev1")


def test_sigint_to_the_command_keeps_the_recording(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    path = run_dir / "dataset.h5"
    # a plate large enough that the run is still going when the signal comes, under load too
    proc = subprocess.Popen([sys.executable, "-m", "explorer.cli.main", "live", "--no-figures",
                             "--plate", "2.6x1.6", "--out", str(run_dir)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        deadline = time.monotonic() + 120
        seen = 0
        while seen < 5:
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            assert time.monotonic() < deadline, "no records appeared"
            time.sleep(0.2)
            try:
                seen = len(read_dataset(path)) if path.exists() else 0
            except DatasetError:
                seen = 0  # caught mid-write of the first rows
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    ds = read_dataset(path)
    data = json.loads((run_dir / "result.json").read_text())
    assert data["stopped_because"] == "interrupted"
    assert len(ds) == data["measurements_recorded"] >= seen
    assert "stopped (interrupted)" in out


def test_record_lawnmower_and_csv_goals(tmp_path: Path) -> None:
    plate = ["--plate", "0.9x0.6", "--no-figures"]
    assert main(["record", *plate, "--margin", "0.2", "--spacing", "0.1",
                 "--out", str(tmp_path / "mow")]) == 0
    data = json.loads((tmp_path / "mow" / "result.json").read_text())
    ds = read_dataset(tmp_path / "mow" / "dataset.h5")
    assert data["stopped_because"] == "path_done" and data["mode"] == "record"
    assert len(ds) == data["steps"]
    xy = np.asarray(data["trace"]["sensor_xy"])
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert steps.max() <= 0.02 + 0.003  # one measurement per Δ = 2 cm (robot tolerance 2 mm)
    # the lawn-mower rows: y = 0.2, 0.3, 0.4 from x = 0.25 to 0.65, turns of radius 5 cm
    assert xy[:, 1].min() > 0.199 and xy[:, 1].max() < 0.401
    assert xy[:, 0].min() > 0.199 and xy[:, 0].max() < 0.701
    goals = tmp_path / "goals.csv"
    goals.write_text("x,y\n0.3,0.2  # first\n\n0.3,0.4\n")
    np.testing.assert_array_equal(read_goals(goals), [[0.3, 0.2], [0.3, 0.4]])
    assert main(["record", *plate, "--goals", str(goals), "--out", str(tmp_path / "csv")]) == 0
    data = json.loads((tmp_path / "csv" / "result.json").read_text())
    np.testing.assert_allclose(data["trace"]["sensor_xy"][-1], [0.3, 0.4], atol=0.003)
    assert data["distance_m"] == pytest.approx(0.1 + 0.2, abs=0.005)  # from the start (0.2, 0.2)
    goals.write_text("0.3,0.2\n0.3,north\n")
    with pytest.raises(UgwError, match="line 2"):
        read_goals(goals)


def _lab_like(plate: Plate, start_pose: np.ndarray, cfg: Config) -> LiveAdapters:
    """Twins wired as a lab run would be: the loop is not told the plate."""
    clock, rng = SimulatedClock(), np.random.default_rng(3)
    robot = SimulatedRobot(start_pose, clock, sensor_offset=(0.0, 0.0))
    tracker = SimulatedPoseSource(lambda _t: robot.pose, clock, rng, position_noise=0.001)
    sim = PulseEchoSimulator.from_config(cfg, plate)
    acq = SimulatedAcquisition(lambda _t: sim.measure(robot.sensor_xy, rng),
                               cfg.signal.sampling_rate, clock)
    return LiveAdapters(acq, tracker, robot, (0.0, 0.0), now=clock.now, wait=clock.advance,
                        poll_period=0.0, names="twin-as-lab")


def test_lab_mode_reports_area_without_ground_truth(tmp_path: Path) -> None:
    cfg = Config().replace(**{"explorer.max_distance": 1.0})
    plate = Plate.rectangle(1.7, 1.0)
    run = LiveRun(cfg, tmp_path / "lab.h5",
                  adapters=_lab_like(plate, np.array([0.3, 0.3, 0.5]), cfg))
    result = run.run()
    data = result.to_json()
    assert data["plate_true"]["corners"] is None and data["coverage"] is None
    assert data["stopped_because"] == "max_distance"
    assert 0.1 < data["in_plate_area_m2"] < plate.area
    assert data["trace"]["in_plate_area_m2"][-1] == pytest.approx(data["in_plate_area_m2"])
    ds = read_dataset(tmp_path / "lab.h5")
    assert ds.ground_truth_corners is None and len(ds) == result.measurements
    # every tracked sensor position the loop used lies on the (unknown to it) plate
    assert plate.contains(np.asarray(data["trace"]["sensor_xy"])).all()


def test_unsupported_setups_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="backend.kind"):
        LiveRun(Config().replace(**{"backend.kind": "ekf"}), tmp_path / "a.h5")
    lab = LabSettings(acquisition="simulated", pose="aruco", robot="manual")
    with pytest.raises(ConfigError, match="not supported"):
        lab_adapters(Config(), lab)
    assert lab_adapters(Config(), LabSettings()) is None
    (tmp_path / "taken.h5").write_bytes(b"")
    with pytest.raises(DatasetError, match="taken.h5"):
        LiveRun(SHORT, tmp_path / "taken.h5")


def test_lab_toml_wires_real_adapters_up_to_the_missing_driver(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    nidaqmx = pytest.importorskip("nidaqmx")
    pytest.importorskip("cv2")
    try:
        version = nidaqmx.system.System.local().driver_version
        pytest.skip(f"the NI-DAQmx driver {version} is installed here")
    except nidaqmx.errors.Error:
        pass  # the machines this suite runs on: no driver
    lab = tmp_path / "lab.toml"
    lab.write_text('[lab]\nacquisition = "nidaq"\npose = "aruco"\nrobot = "manual"\n'
                   '[lab.aruco]\nimages = []\n[lab.manual]\ntolerance = 0.02\n')
    assert main(["live", "--lab", str(lab), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]] and "NI-DAQmx driver not found" in err[0]
    assert not (tmp_path / "out" / "dataset.h5").exists()


def test_live_window_draws_the_map_every_few_measurements(tmp_path: Path) -> None:
    import warnings

    import matplotlib.pyplot as plt

    import explorer.experiments.plots as plots
    from explorer.cli.live import LiveWindow

    window = LiveWindow(plots.FrameRecorder(0.15), plt, every=2)  # Agg stands in for a display
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "Agg is non-interactive"
        LiveRun(SHORT, tmp_path / "d.h5", observer=window).run()
    title = window.ax.get_title()
    window.close()
    assert title.startswith("step ") and int(title.split()[1].rstrip(":")) % 2 == 0
