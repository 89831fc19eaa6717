"""The fault-injection campaign (`ugw stress`): rows, crashes, the CLI."""

import json

import pytest

import explorer.sim.run
from explorer.cli.main import main
from explorer.experiments.benchmark import RunRecord
from explorer.experiments.stress import Cell, FaultRun, run_campaign, summarize, write_outputs
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

#: a small plate, a short run: one exploration takes well under a second
TINY = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
        "explorer.start_y": 0.3, "explorer.max_distance": 0.6}
ROW_KEYS = {"scenario", "strength", "strategy", "runs", "crashes", "margin_violations",
            "min_edge_distance_m", "coverage", "error_coverage", "ended"}


def _record(seed, min_edge, coverage, stopped="no_valid_frontier"):
    return RunRecord("proposed", seed, [0.0, 1.0], [0.0, coverage], [0.0, 0.01 * seed],
                     min_edge, stopped, 2)


def test_row_matches_closed_form():
    records = [_record(0, 0.15, 0.9), _record(1, 0.04, 0.5, "max_distance"),
               _record(2, -0.01, 0.7), _record(3, 0.2, 0.8, "crash: Traceback ...")]
    row = summarize(Cell("outlier_long", 0.1), "proposed", records)
    assert set(row) == ROW_KEYS
    assert row["runs"] == 4 and row["crashes"] == 1 and row["margin_violations"] == 2
    assert row["min_edge_distance_m"] == -0.01
    assert row["coverage"] == pytest.approx(0.75) and row["error_coverage"] == pytest.approx(0.015)
    assert row["ended"] == {"crash": 1, "max_distance": 1, "no_valid_frontier": 2}


def test_cells_parse_names_and_strengths():
    assert Cell.parse("outlier_long") == Cell("outlier_long", 0.1)
    assert Cell.parse(" tag_noise:0.02 ") == Cell("tag_noise", 0.02)
    with pytest.raises(ConfigError, match="scenario daq_nan: strength must be in"):
        Cell.parse("daq_nan:2")
    with pytest.raises(ConfigError, match="'outliers': unknown"):
        Cell.parse("outliers:0.1")


def test_a_crash_inside_a_run_is_counted_not_raised(monkeypatch, tmp_path):
    real_build = explorer.sim.run.build

    def flaky(config, **parts):
        run = real_build(config, **parts)
        if config.seed == 1:
            def crash():
                run.explorer.measure()
                raise RuntimeError("boom in the loop")

            run.explorer.run = crash
        return run

    monkeypatch.setattr(explorer.sim.run, "build", flaky)
    cfg = Config().replace(**TINY)
    campaign = run_campaign(cfg, [Cell("none", 0.0)], ["proposed"], 2, workers=1,
                            progress=False)
    (row,) = campaign.rows()
    assert row["runs"] == 2 and row["crashes"] == 1 and row["ended"]["crash"] == 1
    crashed = campaign.cells[0].records[1]
    assert crashed.steps == 1 and crashed.min_edge_distance_m > 0.1   # its trace so far
    write_outputs(campaign, tmp_path)
    log = (tmp_path / "crashes.log").read_text()
    assert "none proposed seed 1" in log and "RuntimeError: boom in the loop" in log
    # a crash before the run exists (here: a bad strength reaching the worker) is counted too
    assert FaultRun("tag_noise", 5.0)(cfg).stopped_because.startswith("crash: Traceback")


def test_cli_writes_valid_rows_for_two_tiny_runs(tmp_path, capsys):
    (tmp_path / "tiny.toml").write_text(
        "[explorer]\nmax_distance = 0.6\n", encoding="utf-8")
    out = tmp_path / "out"
    code = main(["stress", "--runs", "2", "--scenarios", "none,outlier_long:0.2,daq_nan",
                 "--workers", "1", "--no-progress", "--plate", "0.8x0.6", "--start", "0.3,0.3",
                 "--config", str(tmp_path / "tiny.toml"), "--out", str(out)])
    assert code == 0
    result = json.loads((out / "result.json").read_text())
    rows = result["rows"]
    assert [(r["scenario"], r["strength"]) for r in rows] == [
        ("none", 0.0), ("outlier_long", 0.2), ("daq_nan", 0.1)]
    for r in rows:
        assert set(r) == ROW_KEYS and r["strategy"] == "proposed" and r["runs"] == 2
        assert r["crashes"] == 0 and sum(r["ended"].values()) == 2
        assert 0.0 < r["coverage"] <= 1.0 and r["min_edge_distance_m"] > 0.05
        assert r["margin_violations"] == 0
    assert len(result["runs"]) == 6 and not (out / "stress.json").exists()
    assert len((out / "runs.jsonl").read_text().splitlines()) == 6
    assert (out / "table.md").read_text().startswith("| scenario |")
    assert (out / "stress.png").stat().st_size > 0 and (out / "config.toml").exists()
    assert "ugw stress: 3 scenarios x 1 strategies x 2 runs" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--scenarios", "gremlins"], "scenario 'gremlins': unknown"),
    (["--scenarios", "tag_jump:-1"], "scenario tag_jump: strength must be in"),
    (["--strategies", "greedy"], "--strategies: unknown greedy"),
    (["--runs", "0"], "--runs must be >= 1"),
])
def test_cli_bad_arguments_are_one_line_errors(tmp_path, capsys, argv, message):
    assert main(["stress", *argv, "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_process_pool_gives_the_in_process_records():
    cfg = Config().replace(**TINY)
    cells = [Cell("outlier_long", 0.3)]
    pooled, local = (run_campaign(cfg, cells, ["proposed"], 2, workers=w, progress=False)
                     for w in (2, 1))
    assert pooled.cells[0].records == local.cells[0].records
    assert pooled.rows() == local.rows()
