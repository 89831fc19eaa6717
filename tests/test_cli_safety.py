"""The command line refuses unsafe set-ups before any motion, keeps one run per folder,
says what failed in one line, keeps an interrupted run, and exits with documented codes."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from explorer.cli.common import EXIT_FAULT, EXIT_INTERRUPTED, exit_code
from explorer.cli.main import main
from explorer.engine.progress import CoverageBar
from explorer.planning.envelope import SafetyEnvelope
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

SHORT = '[explorer]\nmax_distance = 0.4\n'


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.fixture
def short_config(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT, encoding="utf-8")
    return path


# -- the safety envelope -------------------------------------------------------------------

def test_a_plate_too_small_for_the_margin_is_refused_before_motion(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["explore", "--plate", "0.3x0.3", "--out", str(out)]) == 1
    line = one_error_line(capsys)
    assert "0.3 × 0.3 m plate is too small" in line and "0.320 m" in line
    assert not out.exists()   # nothing ran, nothing is left


def test_a_start_inside_the_margin_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["explore", "--start", "0.05,0.05", "--out", str(out)]) == 1
    line = one_error_line(capsys)
    assert "0.050 m from the nearest edge" in line and "safety margin 0.137 m" in line
    assert not out.exists()


def test_the_envelope_numbers() -> None:
    env = SafetyEnvelope.from_config(Config(), sensor_offset=(0.0, 0.0))
    assert env.margin == pytest.approx(0.1367, abs=1e-3)
    assert env.min_side == pytest.approx(2 * 0.15 + 0.02)     # ρ = 0.15 > m
    env.check_plate()                                          # 1.7 × 1.0 m is fine
    env.check_start(0.2, 0.2)
    with pytest.raises(ConfigError, match="off the plate"):
        env.check_start(-0.1, 0.2)
    long_arm = SafetyEnvelope.from_config(Config().replace(**{"plate.height": 0.45}),
                                          sensor_offset=(0.32, 0.0))
    with pytest.raises(ConfigError, match="sensor offset 0.320"):
        long_arm.check_plate()                                 # 0.45 < 0.137 + 0.32


def test_record_goals_outside_the_safe_area_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    goals = tmp_path / "goals.csv"
    goals.write_text("x,y\n0.3,0.3\n5,5\n", encoding="utf-8")
    out = tmp_path / "rec"
    assert main(["record", "--goals", str(goals), "--out", str(out)]) == 1
    line = one_error_line(capsys)
    assert "goal 2 (5, 5) m is outside the safe area" in line and str(goals) in line
    assert not out.exists()   # no dataset was created, the robot never moved


def test_a_lawnmower_margin_inside_the_safety_margin_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["record", "--margin", "0.05", "--out", str(tmp_path / "rec")]) == 1
    assert "--margin 0.05: lawn-mower point 1" in one_error_line(capsys)


# -- one run per folder, nothing left by a failure -------------------------------------------

def test_a_non_empty_out_is_refused_and_overwrite_empties_it(
        tmp_path: Path, short_config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["explore", "--config", str(short_config), "--out", str(out), "--no-gif"]) == 0
    (out / "exploration.gif").write_bytes(b"old")
    (out / "snapshot_step9999.png").write_bytes(b"old")
    capsys.readouterr()
    assert main(["explore", "--config", str(short_config), "--out", str(out)]) == 1
    assert "output folder is not empty" in one_error_line(capsys)
    assert main(["explore", "--config", str(short_config), "--out", str(out), "--no-gif",
                 "--overwrite"]) == 0
    assert not (out / "exploration.gif").exists()
    assert not (out / "snapshot_step9999.png").exists()
    assert (out / "result.json").is_file()


def test_overwrite_never_empties_a_folder_that_is_not_a_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "thesis.tex").write_text("precious", encoding="utf-8")
    assert main(["explore", "--out", str(tmp_path), "--overwrite"]) == 1
    assert "holds no config.toml" in one_error_line(capsys)
    assert (tmp_path / "thesis.tex").read_text(encoding="utf-8") == "precious"


def test_a_failed_command_leaves_nothing_behind(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "proc"
    assert main(["process", str(tmp_path / "nonexistent.h5"), "--out", str(out)]) == 1
    assert "no such dataset file" in one_error_line(capsys)
    assert not out.exists()


def test_an_existing_dataset_gets_one_line_naming_overwrite(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "d.h5"
    target.write_bytes(b"")
    assert main(["simulate-dataset", "--dataset", str(target), "--out",
                 str(tmp_path / "sim")]) == 1
    line = one_error_line(capsys)
    assert line == (f"ugw simulate-dataset: error: {target}: dataset file exists; choose "
                    "another file or pass --overwrite (overwrite=True) to replace it")


def test_a_bad_strategy_in_a_config_file_names_the_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[explorer]\nstrategy = "bogus"\n', encoding="utf-8")
    assert main(["explore", "--config", str(bad), "--out", str(tmp_path / "o")]) == 1
    line = one_error_line(capsys)
    assert line.startswith(f"ugw explore: error: {bad}: explorer.strategy:") and "bogus" in line


# -- version, exit codes, progress ------------------------------------------------------------

def test_version_and_provenance_in_result_json(tmp_path: Path, short_config: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith("ugw 0.1.0 (")
    out = tmp_path / "run"
    assert main(["explore", "--config", str(short_config), "--out", str(out), "--no-gif"]) == 0
    data = json.loads((out / "result.json").read_text(encoding="utf-8"))
    assert data["ugw_version"] == "0.1.0"
    commit = data["git_commit"]
    assert commit is None or (len(commit) == 40 and int(commit, 16) >= 0)


@pytest.mark.parametrize(("stop", "code"), [
    ("no_valid_frontier", 0), ("max_distance", 0), ("path_done", 0),
    ("sensor_off_plate", 3), ("inconsistent_estimate", 3), ("acquisition_fault", 3),
    ("tracker_lost", 3), ("signal_lost", 3), ("interrupted", 130)])
def test_exit_code_of_each_stop(stop: str, code: int) -> None:
    assert exit_code(stop) == code


def test_an_explore_run_that_ends_off_the_plate_exits_3(
        tmp_path: Path, short_config: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import explorer.sim.run as sim_run

    real = sim_run.run_exploration

    def off_plate(config: Config, **kwargs: object) -> object:
        return dataclasses.replace(real(config, **kwargs), stopped_because="sensor_off_plate")

    monkeypatch.setattr(sim_run, "run_exploration", off_plate)
    out = tmp_path / "run"
    assert main(["explore", "--config", str(short_config), "--out", str(out),
                 "--no-gif"]) == EXIT_FAULT
    assert "sensor_off_plate (exit code 3)" in capsys.readouterr().err
    assert (out / "result.json").is_file()   # the run is kept: it is the evidence


def test_the_progress_line_shows_coverage_distance_and_measurements(
        capsys: pytest.CaptureFixture[str]) -> None:
    bar = CoverageBar("coverage", 30.0)
    bar.update(0.5, 1.2, 10)
    bar._bar.refresh()
    bar.close()
    text = capsys.readouterr().err
    assert "coverage  50.0 %" in text and "1.20 of ≤ 30 m, 10 measurements" in text
    assert " ," not in text and "] ," not in text


# -- Ctrl-C -----------------------------------------------------------------------------------

def test_ctrl_c_keeps_a_partial_explore_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "explorer.cli.main", "explore", "--backend", "factor-graph",
         "--out", str(out), "--no-gif"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list(out.glob("config.toml")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(4.0)   # a few seconds of exploring
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED, err
    data = json.loads((out / "result.json").read_text(encoding="utf-8"))
    assert data["stopped_because"] == "interrupted"
    assert data["steps"] > 0 and len(data["trace"]["distance_m"]) == data["steps"]
    assert list(out.glob("snapshot_step*.png")) and (out / "trajectory.tum").is_file()
    assert "\nugw explore: interrupted (exit code 130)" in "\n" + err
