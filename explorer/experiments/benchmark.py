"""Monte-Carlo comparison of exploration strategies (thesis Tables 3.2 / 4.1, Figs. 3.11 / 4.2).

Each strategy runs N explorations with seeds 0 … N−1 (offset by config.seed) on the same
configuration, in a local process pool, on a Dask cluster or in-process (`run_jobs`). The
summary per strategy (`summarize`) gives c_X, the final coverage and the smallest true
sensor-to-edge distance. The physical bound (explorer.experiments.oracle) is the reference
row ``oracle``; the thesis' own numbers sit beside the simulated ones with their source.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from explorer.experiments.metrics import (
    CoverageBands,
    CoverageStat,
    common_distance_axis,
    coverage_bands,
    coverage_statistics,
)
from explorer.experiments.oracle import ORACLE_TARGETS, OracleResult, oracle_from_config
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.io.results import write_json

#: coverage levels of the table: c70, c80 (Table 3.2), c83 (Table 4.1)
TARGETS: tuple[float, ...] = (0.70, 0.80, 0.83)
#: a run that comes closer than this to a true edge is a defect (docs/decisions.md)
SAFETY_DISTANCE_M = 0.05
DEFAULT_STRATEGIES: tuple[str, ...] = ("proposed", "closest", "random", "prior", "pathgain")

#: the thesis' simulation results, mean ± std in metres over 50 runs: {grid: (source, rows)}
THESIS: dict[str, tuple[str, dict[str, dict[float, tuple[float, float]]]]] = {
    "occupancy": ("thesis Table 3.2 (occupancy grid, simulation, 50 runs)", {
        "proposed": {0.70: (2.0, 0.6), 0.80: (4.4, 1.1)},
        "prior": {0.70: (1.3, 0.05), 0.80: (3.8, 0.05)},
        "closest": {0.70: (3.85, 0.6), 0.80: (4.9, 0.5)},
        "random": {0.70: (4.85, 1.25), 0.80: (7.15, 2.2)},
    }),
    "inplate": ("thesis Table 4.1 (in-plate points grid, simulation, 50 runs)", {
        "proposed": {0.70: (1.85, 0.6), 0.83: (3.1, 1.55)},
        "prior": {0.70: (1.0, 0.1), 0.83: (1.7, 0.45)},
        "closest": {0.70: (3.95, 1.5), 0.83: (6.1, 1.9)},
        "random": {0.70: (5.5, 0.7), 0.83: (7.3, 2.1)},
    }),
}
#: the thesis' names of the strategies
THESIS_NAMES = {"proposed": "Proposed", "prior": "With Prior", "closest": "Closest",
                "random": "Random"}

RunFn = Callable[[Config], Any]


@dataclass(frozen=True)
class RunRecord:
    """What the benchmark keeps of one exploration: its trace and how it ended."""

    strategy: str
    seed: int
    distance_m: list[float]
    coverage: list[float]
    error_coverage: list[float]
    min_edge_distance_m: float
    stopped_because: str
    steps: int
    #: how long the run took on its worker; not part of the result (executors differ)
    wall_time_s: float = field(default=0.0, compare=False)

    @classmethod
    def from_result(cls, strategy: str, seed: int, result: Any,
                    wall_time_s: float = 0.0) -> RunRecord:
        """From an `ExplorationResult` (or anything with its trace attributes)."""
        return cls(strategy=strategy, seed=seed, wall_time_s=wall_time_s,
                   distance_m=[float(v) for v in result.distance_m],
                   coverage=[float(v) for v in result.coverage],
                   error_coverage=[float(v) for v in result.error_coverage],
                   min_edge_distance_m=float(result.min_edge_distance_m),
                   stopped_because=str(result.stopped_because), steps=int(result.steps))

    @property
    def trace(self) -> tuple[list[float], list[float]]:
        return self.distance_m, self.coverage

    @property
    def final_coverage(self) -> float:
        return self.coverage[-1] if self.coverage else 0.0

    def to_json(self) -> dict:
        return {"strategy": self.strategy, "seed": self.seed,
                "trace": {"distance_m": self.distance_m, "coverage": self.coverage,
                          "error_coverage": self.error_coverage},
                "distance_m": self.distance_m[-1] if self.distance_m else 0.0,
                "coverage": self.final_coverage,
                "min_edge_distance_m": self.min_edge_distance_m,
                "stopped_because": self.stopped_because, "steps": self.steps,
                "wall_time_s": round(self.wall_time_s, 3)}


def run_one(config: Config, strategy: str, seed: int, run_fn: RunFn | None = None) -> RunRecord:
    """One job: the run of `strategy` with `seed` (picklable, executed on a worker)."""
    if run_fn is None:
        from explorer.sim.run import run_exploration
        run_fn = run_exploration
    cfg = config.replace(seed=seed, **{"explorer.strategy": strategy})
    t0 = time.perf_counter()
    result = run_fn(cfg)
    return RunRecord.from_result(strategy, seed, result, time.perf_counter() - t0)


def _jobs(strategies: Sequence[str], runs: int, first_seed: int) -> list[tuple[str, int]]:
    return [(name, first_seed + k) for name in strategies for k in range(runs)]


def check_jobs(strategies: Sequence[str], runs: int, workers: int | None) -> None:
    """ConfigError for a campaign that cannot run (before any work is spent on it)."""
    if runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {runs}")
    if not strategies:
        raise ConfigError("--strategies: need at least one strategy")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")


def run_jobs(config: Config, strategies: Sequence[str], runs: int, *,
             run_fn: RunFn | None = None, workers: int | None = None,
             scheduler: str | None = None, progress: bool = True) -> list[RunRecord]:
    """Run every (strategy, seed) job and return the records in (strategy, seed) order.

    Seeds are config.seed … config.seed + runs − 1 (0 … N−1 by default). A run is
    ``run_fn(config.replace(seed=s, **{"explorer.strategy": name}))`` (default
    `explorer.sim.run.run_exploration`), a deterministic function of its configuration.
    scheduler: address of an existing Dask distributed scheduler; otherwise a local process
    pool (spawn context) of `workers` processes (default: all cores), or in-process when
    workers == 1. Results are put back in (strategy, seed) order, so the executor never
    changes them.
    """
    check_jobs(strategies, runs, workers)
    from tqdm import tqdm

    jobs = _jobs(strategies, runs, config.seed)
    out: list[RunRecord | None] = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc="benchmark", unit="run", disable=not progress)
    try:
        if scheduler is not None:
            _run_dask(config, jobs, run_fn, scheduler, out, bar)
        elif (workers or os.cpu_count() or 1) == 1:
            for k, (name, seed) in enumerate(jobs):
                out[k] = run_one(config, name, seed, run_fn)
                bar.update()
        else:
            _run_pool(config, jobs, run_fn, min(workers or os.cpu_count() or 1, len(jobs)),
                      out, bar)
    finally:
        bar.close()
    return [r for r in out if r is not None]


#: worker processes get one BLAS/OpenMP thread each (the pool already fills the cores)
_SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _run_pool(config: Config, jobs: list[tuple[str, int]], run_fn: RunFn | None, n: int,
              out: list[RunRecord | None], bar: Any) -> None:
    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
    for k in _SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")  # inherited by the spawned workers
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {pool.submit(run_one, config, name, seed, run_fn): k
                   for k, (name, seed) in enumerate(jobs)}
        for fut in as_completed(futures):
            out[futures[fut]] = fut.result()
            bar.update()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # a failed job stops the rest
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_dask(config: Config, jobs: list[tuple[str, int]], run_fn: RunFn | None,
              scheduler: str, out: list[RunRecord | None], bar: Any) -> None:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install "
                          "'ugw-slam[distributed]'") from None
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except OSError as exc:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    with client:
        futures = [client.submit(run_one, config, name, seed, run_fn, pure=False)
                   for name, seed in jobs]
        index = {f.key: k for k, f in enumerate(futures)}
        for fut in dask_completed(futures, loop=client.loop):
            out[index[fut.key]] = fut.result()
            bar.update()


@dataclass(frozen=True)
class StrategySummary:
    """One row of the table."""

    strategy: str
    n_runs: int
    c: dict[float, CoverageStat]
    final_coverage_mean: float
    final_coverage_std: float
    min_edge_distance_m: float
    stopped_because: dict[str, int]
    mean_run_time_s: float

    def to_json(self) -> dict:
        return {"strategy": self.strategy, "n_runs": self.n_runs,
                "mean_run_time_s": self.mean_run_time_s,
                "c": {f"c{round(t * 100)}": s.to_json() for t, s in self.c.items()},
                "final_coverage_mean": self.final_coverage_mean,
                "final_coverage_std": self.final_coverage_std,
                "min_edge_distance_m": self.min_edge_distance_m,
                "stopped_because": self.stopped_because}


def summarize(records: Sequence[RunRecord], strategy: str,
              targets: Sequence[float] = TARGETS) -> StrategySummary:
    """The table row of one strategy from its runs.

    c_X (explorer.experiments.metrics: first measurement reaching X) as mean ± sample std
    over the runs that reach it and the share of runs that do, the final coverage, and the
    smallest true sensor-to-edge distance over all runs.
    """
    rows = [r for r in records if r.strategy == strategy]
    if not rows:
        raise ConfigError(f"no runs of strategy {strategy!r}")
    final = np.array([r.final_coverage for r in rows])
    stops: dict[str, int] = {}
    for r in rows:
        stops[r.stopped_because] = stops.get(r.stopped_because, 0) + 1
    return StrategySummary(
        strategy=strategy, n_runs=len(rows),
        c={t: coverage_statistics([r.trace for r in rows], t) for t in targets},
        final_coverage_mean=float(final.mean()),
        final_coverage_std=float(final.std(ddof=1)) if len(rows) >= 2 else float("nan"),
        min_edge_distance_m=min(r.min_edge_distance_m for r in rows),
        stopped_because=dict(sorted(stops.items())),
        mean_run_time_s=float(np.mean([r.wall_time_s for r in rows])))


@dataclass(frozen=True)
class BenchmarkResult:
    """Everything `write_outputs` needs: runs, table rows, bands, the bound, the thesis."""

    config: Config
    strategies: tuple[str, ...]
    runs: int
    records: list[RunRecord]
    summaries: dict[str, StrategySummary]
    bands: dict[str, CoverageBands]
    oracle: dict[float, OracleResult]
    targets: tuple[float, ...]
    executor: str
    wall_time_s: float

    @property
    def thesis(self) -> tuple[str, dict[str, dict[float, tuple[float, float]]]]:
        """The thesis table of this grid, or none when the set-up is not the thesis' (its
        1.7 × 1.0 m plate, start (0.2, 0.2) m, point robot, ground-truth poses)."""
        cfg = self.config
        if ((cfg.plate.width, cfg.plate.height, cfg.explorer.start_x, cfg.explorer.start_y)
                != (1.7, 1.0, 0.2, 0.2) or cfg.robot.kind != "particle"
                or cfg.backend.kind != "ground-truth"):
            return ("none (the thesis simulated the 1.7 × 1.0 m plate from (0.2, 0.2) m with "
                    "a point robot and ground-truth poses)", {})
        return THESIS[cfg.explorer.grid]

    @property
    def unsafe_runs(self) -> list[RunRecord]:
        """Runs whose sensor came closer than SAFETY_DISTANCE_M to a true edge (defects)."""
        return [r for r in self.records if r.min_edge_distance_m < SAFETY_DISTANCE_M]


def run_benchmark(config: Config, strategies: Sequence[str] = DEFAULT_STRATEGIES,
                  runs: int = 50, *, run_fn: RunFn | None = None, workers: int | None = None,
                  scheduler: str | None = None, progress: bool = True,
                  oracle: bool = True, targets: Sequence[float] = TARGETS) -> BenchmarkResult:
    """Run the Monte-Carlo comparison and summarise it (nothing is written)."""
    t0 = time.perf_counter()
    strategies = tuple(dict.fromkeys(strategies))
    check_jobs(strategies, runs, workers)
    # the bound first: a start it rejects fails before any run is spent
    levels = tuple(sorted(set(ORACLE_TARGETS) | set(targets)))
    bound = oracle_from_config(config, levels) if oracle else {}
    records = run_jobs(config, strategies, runs, run_fn=run_fn, workers=workers,
                       scheduler=scheduler, progress=progress)
    axis = common_distance_axis([r.trace for r in records], config.explorer.measure_step)
    summaries = {s: summarize(records, s, targets) for s in strategies}
    bands = {s: coverage_bands([r.trace for r in records if r.strategy == s], axis)
             for s in strategies}
    if scheduler is not None:
        executor = f"dask:{scheduler}"
    elif (workers or os.cpu_count() or 1) == 1:
        executor = "in-process"
    else:
        executor = f"process-pool:{min(workers or os.cpu_count() or 1, len(records))}"
    return BenchmarkResult(config=config, strategies=strategies, runs=runs, records=records,
                           summaries=summaries, bands=bands, oracle=bound,
                           targets=tuple(targets), executor=executor,
                           wall_time_s=time.perf_counter() - t0)


# -- tables ---------------------------------------------------------------------------

def _pm(mean: float, std: float) -> str:
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.2f} ± {std:.2f}" if np.isfinite(std) else f"{mean:.2f}"


def table_rows(result: BenchmarkResult) -> list[dict[str, str]]:
    """The table as rows of strings: strategies, the `oracle` row, thesis numbers beside."""
    source, thesis = result.thesis
    rows = []
    for name in result.strategies:
        s = result.summaries[name]
        row = {"method": name}
        for t in result.targets:
            key = f"c{round(t * 100)}"
            row[f"{key} [m]"] = _pm(s.c[t].mean, s.c[t].std)
            row[f"{key} reached"] = f"{s.c[t].n_reached}/{s.c[t].n_runs}"
        for t in result.targets:
            ref = thesis.get(name, {}).get(t)
            row[f"thesis c{round(t * 100)} [m]"] = "—" if ref is None else _pm(*ref)
        row["final coverage [%]"] = _pm(100 * s.final_coverage_mean, 100 * s.final_coverage_std)
        row["min edge distance [cm]"] = f"{100 * s.min_edge_distance_m:.1f}"
        row["source"] = source if name in thesis else "—"
        rows.append(row)
    if result.oracle:
        row = {"method": "oracle"}
        for t in result.targets:
            key = f"c{round(t * 100)}"
            o = result.oracle.get(t)
            row[f"{key} [m]"] = ("not reached" if o is None or o.distance_m is None
                                 else f"{o.distance_m:.2f}")
            row[f"{key} reached"] = "—"
            row[f"thesis c{round(t * 100)} [m]"] = "—"
        margin = next(iter(result.oracle.values())).margin
        row["final coverage [%]"] = "—"
        row["min edge distance [cm]"] = f"≥ {100 * margin:.1f}"
        row["source"] = "physical bound (explorer.experiments.oracle)"
        rows.append(row)
    return rows


def table_markdown(result: BenchmarkResult) -> str:
    rows = table_rows(result)
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(r[c] for c in cols) + " |" for r in rows]
    cfg = result.config
    notes = [
        "",
        f"{result.runs} runs per strategy (seeds {cfg.seed}–{cfg.seed + result.runs - 1}), grid "
        f"`{cfg.explorer.grid}`, robot `{cfg.robot.kind}`, backend `{cfg.backend.kind}`, "
        f"plate {cfg.plate.width:g}×{cfg.plate.height:g} m, start "
        f"({cfg.explorer.start_x:g}, {cfg.explorer.start_y:g}) m; executor "
        f"{result.executor}, wall time {result.wall_time_s:.1f} s.",
        "c_X: travelled distance of the first measurement whose coverage reaches X, mean ± "
        "sample std over the runs that reach X ('reached' counts them).",
        f"Thesis columns: {result.thesis[0]}.",
        "oracle: shortest path from the start whose union of true nearest-edge disks "
        "(measurements every Δ, perfect echoes) reaches X.",
    ]
    if result.unsafe_runs:
        notes.append(f"DEFECT: {len(result.unsafe_runs)} run(s) came closer than "
                     f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge.")
    return "\n".join(lines + notes) + "\n"


def table_csv(result: BenchmarkResult) -> str:
    rows = table_rows(result)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def result_json(result: BenchmarkResult, *, with_runs: bool = True) -> dict:
    """results.json: per-run traces (optional), per-strategy table, bands, bound, thesis."""
    source, thesis = result.thesis
    data: dict[str, Any] = {
        "strategies": list(result.strategies), "runs_per_strategy": result.runs,
        "grid": result.config.explorer.grid, "executor": result.executor,
        "wall_time_s": result.wall_time_s,
        "targets": list(result.targets),
        "table": {s: result.summaries[s].to_json() for s in result.strategies},
        "oracle": {f"c{round(t * 100)}": o.to_json() for t, o in result.oracle.items()},
        "thesis": {"source": source,
                   "rows": {s: {f"c{round(t * 100)}": {"mean_m": m, "std_m": sd}
                                for t, (m, sd) in row.items()} for s, row in thesis.items()}},
        "bands": {s: b.to_json() for s, b in result.bands.items()},
        "unsafe_runs": [(r.strategy, r.seed) for r in result.unsafe_runs],
    }
    if with_runs:
        data["runs"] = [r.to_json() for r in result.records]
    return data


def write_outputs(result: BenchmarkResult, out: Path, figure_name: str = "coverage.png") -> None:
    """results.json (full), result.json (summary), table.md, table.csv and the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from explorer.experiments.plots_benchmark import plot_coverage_bands

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", result_json(result))
    write_json(out / "result.json", result_json(result, with_runs=False))
    (out / "table.md").write_text(table_markdown(result), encoding="utf-8")
    (out / "table.csv").write_text(table_csv(result), encoding="utf-8")
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    plot_coverage_bands(ax, result.bands, result.oracle)
    ax.set_title(f"{result.runs} runs per strategy, {result.config.explorer.grid} grid")
    fig.tight_layout()
    fig.savefig(out / figure_name, dpi=150)
    plt.close(fig)
