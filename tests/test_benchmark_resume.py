"""Campaigns on disk (`ugw benchmark`, `ugw stress`): Ctrl-C keeps every finished run,
`--resume DIR` finishes the campaign with the table of an uninterrupted one, bad scheduler
addresses are one line, table.csv holds numbers, one summary file, exit code 3 for unsafe
runs and crashes, and a progress bar that counts runs.

Real explorations are cut at 0.6 m (≈ 1 s each); elsewhere `fake_run` stands in: coverage
rises linearly at a rate set by the strategy and the seed, so every number is known.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import explorer.experiments.benchmark as bm
import explorer.sim.run
from explorer.cli.main import main
from explorer.experiments.campaign import RUNS_FILE, CampaignSpec, RunLog
from explorer.experiments.runs import Job, RunRecord, execute
from explorer.experiments.stress import Cell, run_campaign
from explorer.experiments.stress import write_outputs as write_stress
from explorer.experiments.tables import write_outputs
from ugw_slam.core.config import Config

ROOT = Path(__file__).resolve().parents[1]
SHORT = Config().replace(**{"explorer.max_distance": 0.6})
RATES = {"proposed": 0.5, "random": 0.2}  # coverage per metre


def fake_run(config: Config) -> SimpleNamespace:
    """Coverage min(rate·d, 0.95) every 2 cm over 6 m; the sensor stays 10–15 cm off the edges."""
    rate = RATES[config.explorer.strategy] * (1.0 + 0.1 * config.seed)
    d = np.arange(0.0, 6.0 + 1e-9, 0.02)
    cov = np.minimum(rate * d, 0.95)
    edge = 0.1 + 0.05 * np.random.default_rng(config.seed).random()
    return SimpleNamespace(distance_m=d.tolist(), coverage=cov.tolist(),
                           error_coverage=(0.01 * cov).tolist(), min_edge_distance_m=edge,
                           stopped_because="no_valid_frontier", steps=len(d))


class CtrlCOnCall:
    """A run function that presses Ctrl-C on its `n`-th call and counts the (strategy, seed)
    it ran."""

    def __init__(self, n: int | None = None, run=fake_run) -> None:
        self.n, self.run, self.calls = n, run, []

    def __call__(self, config: Config):
        self.calls.append((config.explorer.strategy, config.seed))
        if len(self.calls) == self.n:
            raise KeyboardInterrupt
        return self.run(config)


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def numbers(summary: dict) -> dict:
    """The table's numbers of a result.json: c_X mean, std, reached; final coverage; edges."""
    return {name: ({k: (c["mean_m"], c["std_m"], c["n_reached"]) for k, c in row["c"].items()},
                   row["final_coverage_mean"], row["final_coverage_std"],
                   row["min_edge_distance_m"], row["stopped_because"])
            for name, row in summary["table"].items()}


# -- Ctrl-C keeps every finished run; --resume finishes with the same table -----------------

def test_record_round_trips_through_runs_jsonl(tmp_path):
    rec = RunRecord.from_result("proposed", 3, fake_run(Config(seed=3)), wall_time_s=1.25)
    crashed = RunRecord("proposed", 4, [], [], [], float("nan"), "crash: Traceback ...", 0)
    log = RunLog.start(tmp_path, CampaignSpec("benchmark", ("proposed",), 2, 3))
    log.append(Job("proposed", 3), rec)
    log.append(Job("proposed", 4), crashed)
    back = RunLog.resume(tmp_path, "benchmark").done
    assert back[("proposed", 3)] == rec and back[("proposed", 3)].wall_time_s == 1.25
    assert np.isnan(back[("proposed", 4)].min_edge_distance_m)   # written as null
    assert lines(tmp_path / RUNS_FILE)[1]["min_edge_distance_m"] is None


def test_interrupted_benchmark_keeps_its_runs_and_resume_gives_the_same_table(tmp_path):
    strategies = ("proposed", "random")
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    whole.mkdir()
    cut.mkdir()
    spec = CampaignSpec("benchmark", strategies, 2, 0)
    full = bm.run_benchmark(SHORT, strategies, 2, workers=1, progress=False, oracle=False,
                            log=RunLog.start(whole, spec))
    write_outputs(full, whole)
    # Ctrl-C during the 3rd of 4 real runs: the two finished ones are on disk
    ctrl_c = CtrlCOnCall(3, explorer.sim.run.run_exploration)
    with pytest.raises(KeyboardInterrupt):
        bm.run_benchmark(SHORT, strategies, 2, run_fn=ctrl_c, workers=1, progress=False,
                         oracle=False, log=RunLog.start(cut, spec))
    assert [(r["strategy"], r["seed"]) for r in lines(cut / RUNS_FILE)] == [
        ("proposed", 0), ("proposed", 1)]
    # --resume runs the other two only, and the campaign is the uninterrupted one
    again = CtrlCOnCall(None, explorer.sim.run.run_exploration)
    log = RunLog.resume(cut, "benchmark")
    assert log.spec == spec and len(log.done) == 2
    resumed = bm.run_benchmark(SHORT, strategies, 2, run_fn=again, workers=1, progress=False,
                               oracle=False, log=log)
    write_outputs(resumed, cut)
    assert again.calls == [("random", 0), ("random", 1)] and resumed.resumed == 2
    assert resumed.records == full.records
    a, b = (json.loads((d / "result.json").read_text()) for d in (whole, cut))
    assert numbers(a) == numbers(b)
    assert a["table"]["proposed"]["final_coverage_mean"] > 0.05
    assert (whole / "table.csv").read_text() == (cut / "table.csv").read_text()
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in lines(whole / RUNS_FILE)]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"}
                     for r in lines(cut / RUNS_FILE)]


def test_a_run_cut_short_while_written_is_dropped_on_resume(tmp_path):
    log = RunLog.start(tmp_path, CampaignSpec("benchmark", ("proposed",), 3, 0))
    for seed in (0, 1):
        log.append(Job("proposed", seed), RunRecord.from_result("proposed", seed,
                                                                 fake_run(Config(seed=seed))))
    with (tmp_path / RUNS_FILE).open("a") as f:
        f.write('{"strategy": "proposed", "seed": 2, "trace": {"dist')   # killed mid-line
    assert set(RunLog.resume(tmp_path, "benchmark").done) == {("proposed", 0), ("proposed", 1)}
    assert len(lines(tmp_path / RUNS_FILE)) == 2


@pytest.fixture
def fake_world(monkeypatch):
    """`ugw benchmark` on `fake_run` (in-process workers) without the 6-s oracle search."""
    monkeypatch.setattr(bm, "oracle_from_config", lambda config, levels: {})
    monkeypatch.setattr(explorer.sim.run, "run_exploration", fake_run)
    return monkeypatch


BENCH = ["benchmark", "--runs", "2", "--strategies", "proposed,random", "--workers", "1",
         "--no-progress"]


def test_cli_ctrl_c_then_resume_needs_no_other_flags(tmp_path, fake_world, capsys):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*BENCH, "--out", str(whole)]) == 0
    ctrl_c = CtrlCOnCall(3)
    fake_world.setattr(explorer.sim.run, "run_exploration", ctrl_c)
    assert main([*BENCH, "--seed", "0", "--out", str(cut)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert len(lines(cut / RUNS_FILE)) == 2
    assert json.loads((cut / "campaign.json").read_text()) == {
        "command": "benchmark", "strategies": ["proposed", "random"], "runs": 2,
        "first_seed": 0, "scenarios": []}
    again = CtrlCOnCall()
    fake_world.setattr(explorer.sim.run, "run_exploration", again)
    assert main(["benchmark", "--resume", str(cut), "--workers", "1", "--no-progress"]) == 0
    assert again.calls == [("random", 0), ("random", 1)]
    assert "2 runs resumed" in capsys.readouterr().out
    assert (whole / "table.csv").read_text() == (cut / "table.csv").read_text()
    a, b = (json.loads((d / "result.json").read_text()) for d in (whole, cut))
    assert numbers(a) == numbers(b) and b["resumed_runs"] == 2


@pytest.mark.parametrize("argv, message", [
    (["--runs", "3"], "--runs 3 contradicts the campaign being resumed (--runs 2)"),
    (["--strategies", "prior"], "--strategies prior contradicts"),
    (["--seed", "5"], "--seed 5 contradicts"),
    (["--plate", "2x1"], "--plate contradicts"),
])
def test_resume_refuses_flags_that_contradict_the_campaign(tmp_path, fake_world, capsys,
                                                            argv, message):
    assert main([*BENCH, "--out", str(tmp_path / "c")]) == 0
    capsys.readouterr()
    assert main(["benchmark", "--resume", str(tmp_path / "c"), *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    # the same values as the campaign's are accepted
    assert main(["benchmark", "--resume", str(tmp_path / "c"), "--runs", "2", "--seed", "0",
                 "--strategies", "proposed,random", "--workers", "1", "--no-progress"]) == 0


def test_resume_refuses_a_folder_without_a_campaign(tmp_path, capsys):
    Config().write(tmp_path / "config.toml")
    for command in ("benchmark", "stress"):
        assert main([command, "--resume", str(tmp_path)]) == 1
        err = capsys.readouterr().err
        assert f"no campaign.json in it (not the folder of a ugw {command} campaign)" in err
        assert err.count("\n") == 1


def fake_fault_world(monkeypatch, crash_seed: int | None = None, edge: float = 0.12,
                     ctrl_c_on: int | None = None) -> list:
    """FaultRun on a stub world: `fake_run`'s trace, one crash or Ctrl-C on request."""
    calls: list = []

    def build(config, **parts):
        calls.append(config.seed)
        if len(calls) == ctrl_c_on:
            raise KeyboardInterrupt
        if config.seed == crash_seed:
            raise RuntimeError("boom")
        return SimpleNamespace(explorer=SimpleNamespace(run=lambda: None), config=config)

    def result_of(run, stop):
        out = fake_run(run.config)
        out.min_edge_distance_m = edge
        return out

    monkeypatch.setattr(explorer.sim.run, "build", build)
    monkeypatch.setattr(explorer.sim.run, "result_of", result_of)
    return calls


def test_interrupted_stress_resumes_per_scenario_strength_strategy_and_seed(tmp_path,
                                                                            monkeypatch):
    cells = [Cell("none", 0.0), Cell("outlier_long", 0.2)]
    spec = CampaignSpec("stress", ("proposed",), 2, 0, (("none", 0.0), ("outlier_long", 0.2)))
    fake_fault_world(monkeypatch)
    whole = run_campaign(Config(), cells, ["proposed"], 2, workers=1, progress=False)
    calls = fake_fault_world(monkeypatch, ctrl_c_on=3)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(Config(), cells, ["proposed"], 2, workers=1, progress=False,
                     log=RunLog.start(tmp_path, spec))
    assert [(r["scenario"], r["strength"], r["seed"]) for r in lines(tmp_path / RUNS_FILE)] == [
        ("none", 0.0, 0), ("none", 0.0, 1)]
    calls.clear()
    log = RunLog.resume(tmp_path, "stress")
    assert set(log.done) == {("none", 0.0, "proposed", 0), ("none", 0.0, "proposed", 1)}
    resumed = run_campaign(Config(), cells, ["proposed"], 2, workers=1, progress=False, log=log)
    assert calls == [0, 1] and resumed.resumed == 2   # outlier_long's two seeds only
    assert resumed.rows() == whole.rows()
    assert [c.records for c in resumed.cells] == [c.records for c in whole.cells]


def test_ctrl_c_stops_the_process_pool_at_once_without_a_traceback(tmp_path):
    """SIGINT to the whole process group (a terminal's Ctrl-C) while 2 workers run."""
    script = tmp_path / "campaign.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        from types import SimpleNamespace
        from pathlib import Path
        sys.path.insert(0, {str(ROOT)!r})
        from explorer.experiments.benchmark import run_benchmark
        from explorer.experiments.campaign import CampaignSpec, RunLog
        from ugw_slam.core.config import Config

        def slow_run(config):
            from tqdm import tqdm
            tqdm(total=1, disable=True).close()   # a worker's bar (a lock) like the real runs
            time.sleep(0.4)
            return SimpleNamespace(distance_m=[0.0, 0.02], coverage=[0.1, 0.2],
                                   error_coverage=[0.0, 0.0], min_edge_distance_m=0.2,
                                   stopped_because="no_valid_frontier", steps=2)

        if __name__ == "__main__":
            out = Path(sys.argv[1])
            log = RunLog.start(out, CampaignSpec("benchmark", ("proposed",), 40, 0))
            try:
                run_benchmark(Config(), ["proposed"], 40, run_fn=slow_run, workers=2,
                              oracle=False, log=log)
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                sys.exit(130)
    """))
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    runs = tmp_path / RUNS_FILE
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if runs.exists() and len(runs.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and time.monotonic() - t0 < 5.0
    assert "Traceback" not in err and "Warning" not in err and "leaked" not in err
    assert err.rstrip().endswith("interrupted")
    kept = lines(runs)
    assert 2 <= len(kept) < 40 and all(r["strategy"] == "proposed" for r in kept)
    assert len({r["seed"] for r in kept}) == len(kept)


# -- a bad --scheduler is one line, at once -----------------------------------------------

@pytest.mark.parametrize("address, message", [
    ("garbage", "--scheduler 'garbage': not an address PROTOCOL://HOST:PORT"),
    ("tcp://127.0.0.1", "--scheduler 'tcp://127.0.0.1': not an address PROTOCOL://HOST:PORT"),
    ("tcp://127.0.0.1:1", "--scheduler 'tcp://127.0.0.1:1': cannot connect"),
])
def test_bad_scheduler_is_one_line_within_seconds(tmp_path, address, message):
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "explorer.cli.main", "benchmark", "--runs",
                           "1", "--strategies", "proposed", "--scheduler", address, "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=60,
                          cwd=ROOT)
    assert time.monotonic() - t0 < 15.0
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr  # no __del__


def test_a_listener_that_is_not_a_scheduler_is_refused(tmp_path):
    import socket

    from explorer.experiments.runs import check_scheduler
    from ugw_slam.core.errors import ConfigError

    with socket.create_server(("127.0.0.1", 0)) as server:   # accepts, never answers
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match="no Dask scheduler answers there within 1 s"):
            check_scheduler(address, timeout_s=1.0)
        assert time.monotonic() - t0 < 5.0


# -- table.csv holds numbers; one summary file ----------------------------------------------

def test_csv_cells_are_numbers_with_mean_and_std_apart(tmp_path, fake_world):
    from explorer.experiments.oracle import OracleResult

    bound = {t: OracleResult(t, 0.8 + t / 10, None, t, np.zeros((0, 2)), np.zeros(2), 0.15, 1)
             for t in bm.TARGETS}
    fake_world.setattr(bm, "oracle_from_config", lambda config, levels: bound)
    assert main([*BENCH, "--out", str(tmp_path)]) == 0
    rows = {r["method"]: r for r in csv.DictReader((tmp_path / "table.csv").open())}
    summary = json.loads((tmp_path / "result.json").read_text())
    for name in ("proposed", "random"):
        row, table = rows[name], summary["table"][name]
        for key in ("c70", "c80", "c83"):
            c = table["c"][key]
            assert float(row[f"{key}_mean_m"]) == c["mean_m"]
            assert float(row[f"{key}_std_m"]) == c["std_m"]
            assert int(row[f"{key}_reached"]) == c["n_reached"] == 2
            assert int(row[f"{key}_runs"]) == 2
        assert float(row["final_coverage_mean"]) == table["final_coverage_mean"]
        assert float(row["final_coverage_std"]) == table["final_coverage_std"]
        assert 0.1 <= float(row["min_edge_distance_m"]) <= 0.15
    # proposed at 0.5 and 0.55 /m reaches 70 % at 1.40 and 1.28 m
    assert float(rows["proposed"]["c70_mean_m"]) == pytest.approx(1.34, abs=1e-9)
    assert float(rows["proposed"]["thesis_c70_mean_m"]) == 2.0
    assert float(rows["proposed"]["thesis_c70_std_m"]) == 0.6
    assert rows["proposed"]["thesis_c83_mean_m"] == ""          # not in Table 3.2
    assert float(rows["oracle"]["c80_mean_m"]) == pytest.approx(0.88)
    assert rows["oracle"]["c80_std_m"] == ""
    assert float(rows["oracle"]["min_edge_distance_m"]) == 0.15
    for row in rows.values():
        for col, cell in row.items():
            if col not in ("method", "source") and cell != "":
                float(cell)   # every other non-empty cell is a number
    assert "1.34 ± 0.08" in (tmp_path / "table.md").read_text()


def test_benchmark_and_stress_write_one_summary_file(tmp_path, fake_world, monkeypatch):
    assert main([*BENCH, "--out", str(tmp_path / "b")]) == 0
    summary = json.loads((tmp_path / "b" / "result.json").read_text())
    assert not (tmp_path / "b" / "results.json").exists()
    assert summary["runs_file"] == "runs.jsonl" and "runs" not in summary
    runs = lines(tmp_path / "b" / "runs.jsonl")
    assert [(r["strategy"], r["seed"]) for r in runs] == [
        ("proposed", 0), ("proposed", 1), ("random", 0), ("random", 1)]
    assert len(runs[0]["trace"]["coverage"]) == 301
    fake_fault_world(monkeypatch)
    campaign = run_campaign(Config(), [Cell("none", 0.0)], ["proposed"], 2, workers=1,
                            progress=False)
    write_stress(campaign, tmp_path / "s")
    assert not (tmp_path / "s" / "stress.json").exists()
    result = json.loads((tmp_path / "s" / "result.json").read_text())
    assert len(result["rows"]) == 1 and len(result["runs"]) == 2
    assert result["runs_file"] == "runs.jsonl" and len(lines(tmp_path / "s" / RUNS_FILE)) == 2


# -- exit code 3 ----------------------------------------------------------------------------

@pytest.mark.parametrize("edge, stop, code", [
    (0.12, "no_valid_frontier", 0),
    (0.03, "no_valid_frontier", 3),      # closer than 5 cm to a true edge
    (0.12, "sensor_off_plate", 3),
])
def test_benchmark_exit_code_3_for_unsafe_runs(tmp_path, fake_world, capsys, edge, stop, code):
    def run(config):
        out = fake_run(config)
        if (config.explorer.strategy, config.seed) == ("random", 1):
            out.min_edge_distance_m, out.stopped_because = edge, stop
        return out

    fake_world.setattr(explorer.sim.run, "run_exploration", run)
    assert main([*BENCH, "--out", str(tmp_path)]) == code
    err = capsys.readouterr().err
    assert ("random#1" in err) == (code == 3)


@pytest.mark.parametrize("crash_seed, edge, code", [(None, 0.12, 0), (1, 0.12, 3),
                                                    (None, 0.04, 3)])
def test_stress_exit_code_3_for_crashes_and_margin_violations(tmp_path, monkeypatch, capsys,
                                                              crash_seed, edge, code):
    fake_fault_world(monkeypatch, crash_seed=crash_seed, edge=edge)
    assert main(["stress", "--runs", "2", "--scenarios", "none", "--workers", "1",
                 "--no-progress", "--out", str(tmp_path)]) == code
    row = json.loads((tmp_path / "result.json").read_text())["rows"][0]
    assert (row["crashes"], row["margin_violations"]) == (
        int(crash_seed is not None), 2 * (edge < bm.SAFETY_DISTANCE_M))


# -- the progress bar counts runs -----------------------------------------------------------

def test_progress_bar_counts_runs_with_an_eta_and_starts_at_the_runs_done(capsys):
    jobs = [Job("proposed", seed, fake_run) for seed in range(4)]
    execute(Config(), jobs, workers=1, desc="benchmark")
    err = capsys.readouterr().err
    assert "benchmark: 100%" in err and "4/4 [" in err and ("run/s" in err or "s/run" in err)
    assert " ," not in err and ",]" not in err
    done = {j.key: RunRecord.from_result(j.strategy, j.seed, fake_run(Config(seed=j.seed)))
            for j in jobs[:3]}
    execute(Config(), jobs, done=done, workers=1, desc="benchmark")
    first = next(p for p in capsys.readouterr().err.split("\r") if p.strip())
    assert "3/4 [" in first and "<?" in first     # the ETA needs a run of this session
