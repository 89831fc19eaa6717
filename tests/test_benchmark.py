"""Benchmark harness: executors agree, tables hold the right numbers, files are written.

The exploration itself is replaced by `fake_run`, a deterministic function of the config
whose c_X is known in closed form: coverage rises linearly at `rate` per metre, one
measurement every 2 cm, so c_X is the first multiple of 2 cm at or above X / rate.
"""

import csv
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import explorer.experiments.benchmark as bm
from explorer.cli.main import main
from explorer.experiments.tables import table_markdown, table_rows, write_outputs
from ugw_slam.core.config import Config

RATES = {"proposed": 0.5, "closest": 0.25, "random": 0.2, "prior": 1.0}  # coverage per metre


def fake_rate(strategy: str, seed: int) -> float:
    return RATES[strategy] * (1.0 + 0.1 * (seed % 3))


def fake_run(config: Config) -> SimpleNamespace:
    """Linear coverage growth capped at 0.95; the run stops after 6 m."""
    strategy, seed = config.explorer.strategy, config.seed
    d = np.arange(0.0, 6.0 + 1e-9, config.explorer.measure_step)
    cov = np.minimum(fake_rate(strategy, seed) * d, 0.95)
    rng = np.random.default_rng(seed)
    return SimpleNamespace(distance_m=d.tolist(), coverage=cov.tolist(),
                           error_coverage=(0.01 * cov).tolist(),
                           min_edge_distance_m=0.1 + 0.05 * rng.random(),
                           stopped_because="no_valid_frontier", steps=len(d))


def expected_c(strategy: str, seed: int, target: float) -> float | None:
    rate = fake_rate(strategy, seed)
    if target > 0.95 or target / rate > 6.0 + 1e-9:
        return None
    return 0.02 * math.ceil(target / rate / 0.02 - 1e-9)


def test_jobs_pass_seed_and_strategy_in_order():
    recs = bm.run_jobs(Config(seed=3), ["random", "prior"], 2, run_fn=fake_run, workers=1,
                       progress=False)
    assert [(r.strategy, r.seed) for r in recs] == [("random", 3), ("random", 4),
                                                     ("prior", 3), ("prior", 4)]
    assert recs[1].coverage[-1] == pytest.approx(min(6.0 * fake_rate("random", 4), 0.95))


def test_summary_matches_closed_form():
    res = bm.run_benchmark(Config(), ["proposed", "closest"], 5, run_fn=fake_run, workers=1,
                           progress=False, oracle=False)
    for name in ("proposed", "closest"):
        s = res.summaries[name]
        for t in bm.TARGETS:
            vals = [v for v in (expected_c(name, k, t) for k in range(5)) if v is not None]
            assert s.c[t].n_reached == len(vals)
            if vals:
                assert s.c[t].mean == pytest.approx(np.mean(vals), abs=1e-9)
            if len(vals) > 1:
                assert s.c[t].std == pytest.approx(np.std(vals, ddof=1), abs=1e-9)
        final = [min(6.0 * fake_rate(name, k), 0.95) for k in range(5)]
        assert s.final_coverage_mean == pytest.approx(np.mean(final))
        assert 0.1 <= s.min_edge_distance_m <= 0.15
    # closest at 0.25–0.3 /m: c83 needs 2.8–3.3 m, reached by all; proposed reaches c70 at
    # 1.18–1.4 m
    assert res.summaries["proposed"].c[0.7].mean == pytest.approx(
        np.mean([expected_c("proposed", k, 0.7) for k in range(5)]))
    assert not res.unsafe_runs
    # mean band at 1 m for proposed is the mean of min(rate·1, 0.95)
    b = res.bands["proposed"]
    k = int(np.argmin(np.abs(b.distance_m - 1.0)))
    assert b.mean[k] == pytest.approx(np.mean([fake_rate("proposed", s) for s in range(5)]))


def test_process_pool_and_dask_cluster_give_identical_results():
    from dask.distributed import LocalCluster

    cfg = Config()
    serial = bm.run_jobs(cfg, ["proposed", "random"], 3, run_fn=fake_run, workers=1,
                         progress=False)
    pool = bm.run_jobs(cfg, ["proposed", "random"], 3, run_fn=fake_run, workers=2,
                       progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        dask = bm.run_jobs(cfg, ["proposed", "random"], 3, run_fn=fake_run,
                           scheduler=cluster.scheduler_address, progress=False)
    assert serial == pool == dask
    assert len(serial) == 6


def test_outputs_hold_the_table_the_thesis_and_the_traces(tmp_path):
    res = bm.run_benchmark(Config(), list(RATES), 3, run_fn=fake_run, workers=1,
                           progress=False, oracle=False)
    write_outputs(res, tmp_path)
    md = (tmp_path / "table.md").read_text()
    assert "thesis Table 3.2" in md and "| 2.00 ± 0.60 |" in md
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    by = {r["method"]: r for r in rows}
    assert set(by) == set(RATES)
    assert float(by["proposed"]["thesis_c70_mean_m"]) == 2.0
    assert float(by["proposed"]["thesis_c70_std_m"]) == 0.6
    assert float(by["random"]["thesis_c80_mean_m"]) == 7.15
    assert by["prior"]["thesis_c83_mean_m"] == ""
    assert by["proposed"]["c83_reached"] == "3" and by["proposed"]["c83_runs"] == "3"
    runs = [json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert len(runs) == 12
    assert len(runs[0]["trace"]["coverage"]) == 301
    summary = json.loads((tmp_path / "result.json").read_text())
    assert summary["table"]["prior"]["c"]["c70"]["n_reached"] == 3
    assert (tmp_path / "coverage.png").stat().st_size > 10_000
    assert "runs" not in summary and summary["runs_file"] == "runs.jsonl"
    assert summary["thesis"]["source"].startswith("thesis Table 3.2")
    assert not (tmp_path / "results.json").exists()


def test_inplate_grid_uses_table_4_1_and_flags_unsafe_runs():
    def unsafe(cfg):
        out = fake_run(cfg)
        out.min_edge_distance_m = 0.03 if cfg.seed == 1 else 0.2
        return out

    cfg = Config().replace(**{"explorer.grid": "inplate"})
    res = bm.run_benchmark(cfg, ["proposed"], 2, run_fn=unsafe, workers=1, progress=False,
                           oracle=False)
    row = table_rows(res)[0]
    assert row["thesis c70 [m]"] == "1.85 ± 0.60" and row["thesis c83 [m]"] == "3.10 ± 1.55"
    assert row["thesis c80 [m]"] == "—"
    assert [(r.strategy, r.seed) for r in res.unsafe_runs] == [("proposed", 1)]
    assert "DEFECT" in table_markdown(res)


@pytest.mark.parametrize("override", [{"plate.width": 3.0, "plate.height": 1.5},
                                      {"robot.kind": "unicycle"},
                                      {"backend.kind": "factor-graph"}])
def test_no_thesis_columns_beside_a_set_up_the_thesis_did_not_simulate(override):
    res = bm.run_benchmark(Config().replace(**override), ["proposed"], 2, run_fn=fake_run,
                           workers=1, progress=False, oracle=False)
    row = table_rows(res)[0]
    assert row["thesis c70 [m]"] == "—" and row["source"] == "—"
    assert "Thesis columns: none" in table_markdown(res)


def test_bad_arguments():
    with pytest.raises(bm.ConfigError, match="--runs"):
        bm.run_jobs(Config(), ["proposed"], 0, run_fn=fake_run)
    with pytest.raises(bm.ConfigError, match="--workers"):
        bm.run_jobs(Config(), ["proposed"], 1, run_fn=fake_run, workers=0)


def test_cli_writes_the_table_with_the_oracle_row(tmp_path, monkeypatch, capsys):
    import explorer.sim.run

    monkeypatch.setattr(explorer.sim.run, "run_exploration", fake_run)
    code = main(["benchmark", "--runs", "2", "--strategies", "proposed,prior", "--workers",
                 "1", "--no-progress", "--out", str(tmp_path)])
    assert code == 0
    rows = {r["method"]: r for r in csv.DictReader((tmp_path / "table.csv").open())}
    assert set(rows) == {"proposed", "prior", "oracle", "oracle on the grid"}
    # the bound is below every strategy's c70 and is the default-plate value (test_oracle)
    assert float(rows["oracle"]["c70_mean_m"]) == pytest.approx(0.80, abs=0.04)
    # the grid labels its disks a few measurements late along the same paths
    lag = float(rows["oracle on the grid"]["c70_mean_m"]) - float(rows["oracle"]["c70_mean_m"])
    assert 0.02 <= lag <= 0.2
    assert (tmp_path / "config.toml").exists()
    assert "oracle" in capsys.readouterr().out
    assert main(["benchmark", "--strategies", "nope", "--out", str(tmp_path)]) == 1


def test_tiny_real_benchmark_is_reproducible():
    # 2 runs × 2 strategies of the real exploration loop, cut at 30 cm of travel
    cfg = Config().replace(**{"explorer.max_distance": 0.3})
    res = bm.run_benchmark(cfg, ["proposed", "random"], 2, workers=1, progress=False,
                           oracle=False)
    assert [(r.strategy, r.seed) for r in res.records] == [
        ("proposed", 0), ("proposed", 1), ("random", 0), ("random", 1)]
    for r in res.records:
        assert r.stopped_because == "max_distance"
        assert r.distance_m[0] == 0.0 and r.distance_m[-1] <= 0.3 + 1e-9
        assert len(r.coverage) == len(r.distance_m) == r.steps
        assert r.min_edge_distance_m >= bm.SAFETY_DISTANCE_M
        # one disk of radius 0.2 at the start already covers ≈ 7 % of the plate
        assert 0.03 < r.final_coverage < 0.5
    # the same records from the process pool (fresh interpreters, one BLAS thread each)
    assert bm.run_jobs(cfg, ["proposed", "random"], 2, workers=2, progress=False) == res.records
