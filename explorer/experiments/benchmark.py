"""Monte-Carlo comparison of exploration strategies (thesis Tables 3.2 / 4.1, Figs. 3.11 / 4.2).

Each strategy runs N explorations with seeds 0 … N−1 (offset by config.seed) on the same
configuration, in a local process pool, on a Dask cluster or in-process (`run_jobs`,
explorer.experiments.runs), each finished run kept on disk at once when a `RunLog` is given
(explorer.experiments.campaign: Ctrl-C keeps it, `--resume` skips it). The summary per
strategy (`summarize`) gives c_X, the final coverage and the smallest true sensor-to-edge
distance. The physical bound (explorer.experiments.oracle) is the reference row ``oracle``;
the thesis' own numbers sit beside the simulated ones with their source. The tables and
files are written by explorer.experiments.tables.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from explorer.experiments.campaign import RunLog
from explorer.experiments.metrics import (
    CoverageBands,
    CoverageStat,
    common_distance_axis,
    coverage_bands,
    coverage_statistics,
)
from explorer.experiments.oracle import (
    ORACLE_TARGETS,
    OracleResult,
    grid_bounds,
    oracle_from_config,
)
from explorer.experiments.runs import (
    Job,
    RunFn,
    RunRecord,
    check_scheduler,
    execute,
    executor_name,
)
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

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

#: the stop reason of a run whose sensor left the plate (a defect, like a run below the margin)
SENSOR_OFF_PLATE = "sensor_off_plate"


def benchmark_jobs(strategies: Sequence[str], runs: int, first_seed: int,
                   run_fn: RunFn | None = None) -> list[Job]:
    """The campaign's jobs in (strategy, seed) order."""
    return [Job(name, first_seed + k, run_fn) for name in strategies for k in range(runs)]


def check_jobs(strategies: Sequence[str], runs: int, workers: int | None,
               scheduler: str | None = None) -> None:
    """ConfigError for a campaign that cannot run (before any work is spent on it)."""
    if runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {runs}")
    if not strategies:
        raise ConfigError("--strategies: need at least one strategy")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if scheduler is not None:
        check_scheduler(scheduler)


def run_jobs(config: Config, strategies: Sequence[str], runs: int, *,
             run_fn: RunFn | None = None, workers: int | None = None,
             scheduler: str | None = None, progress: bool = True,
             log: RunLog | None = None) -> list[RunRecord]:
    """Run every (strategy, seed) job and return the records in (strategy, seed) order.

    Seeds are config.seed … config.seed + runs − 1 (0 … N−1 by default). A run is
    ``run_fn(config.replace(seed=s, **{"explorer.strategy": name}))`` (default
    `explorer.sim.run.run_exploration`), a deterministic function of its configuration.
    scheduler: address of an existing Dask distributed scheduler; otherwise a local process
    pool (spawn context) of `workers` processes (default: all cores), or in-process when
    workers == 1 (explorer.experiments.runs.execute). With `log`, the jobs it holds are not
    run again and every finished run is appended to it at once.
    """
    check_jobs(strategies, runs, workers, scheduler)
    return _run_logged(config, benchmark_jobs(strategies, runs, config.seed, run_fn), log,
                       workers=workers, scheduler=scheduler, progress=progress)


def _run_logged(config: Config, jobs: list[Job], log: RunLog | None, *,
                workers: int | None, scheduler: str | None, progress: bool) -> list[RunRecord]:
    return execute(config, jobs, done=None if log is None else log.done,
                   on_record=None if log is None else log.append, workers=workers,
                   scheduler=scheduler, progress=progress, desc="benchmark")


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
    #: runs loaded from runs.jsonl by --resume (not run again in this session)
    resumed: int = 0
    #: c_X of the bound's paths on the occupancy grid (`grid_bounds`; {} on the ch. 4 grid)
    oracle_grid: dict[float, float | None] = field(default_factory=dict)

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
        """Runs whose sensor came closer than SAFETY_DISTANCE_M to a true edge or left the
        plate (defects)."""
        return [r for r in self.records if r.min_edge_distance_m < SAFETY_DISTANCE_M
                or r.stopped_because == SENSOR_OFF_PLATE]


def run_benchmark(config: Config, strategies: Sequence[str] = DEFAULT_STRATEGIES,
                  runs: int = 50, *, run_fn: RunFn | None = None, workers: int | None = None,
                  scheduler: str | None = None, progress: bool = True,
                  oracle: bool = True, targets: Sequence[float] = TARGETS,
                  log: RunLog | None = None) -> BenchmarkResult:
    """Run the Monte-Carlo comparison and summarise it (only `log` is written to).

    With `log` (explorer.experiments.campaign), every finished run is on disk as soon as it
    finishes, and the runs it already holds (a resumed campaign) are not run again.
    """
    t0 = time.perf_counter()
    strategies = tuple(dict.fromkeys(strategies))
    check_jobs(strategies, runs, workers, scheduler)
    # the bound first: a start it rejects fails before any run is spent
    levels = tuple(sorted(set(ORACLE_TARGETS) | set(targets)))
    bound = oracle_from_config(config, levels) if oracle else {}
    on_grid = grid_bounds(config, bound) if config.explorer.grid == "occupancy" else {}
    jobs = benchmark_jobs(strategies, runs, config.seed, run_fn)
    resumed = 0 if log is None else sum(job.key in log.done for job in jobs)
    records = _run_logged(config, jobs, log, workers=workers, scheduler=scheduler,
                          progress=progress)
    axis = common_distance_axis([r.trace for r in records], config.explorer.measure_step)
    summaries = {s: summarize(records, s, targets) for s in strategies}
    bands = {s: coverage_bands([r.trace for r in records if r.strategy == s], axis)
             for s in strategies}
    return BenchmarkResult(config=config, strategies=strategies, runs=runs, records=records,
                           summaries=summaries, bands=bands, oracle=bound,
                           targets=tuple(targets),
                           executor=executor_name(workers, scheduler, len(jobs) - resumed),
                           wall_time_s=time.perf_counter() - t0, resumed=resumed,
                           oracle_grid=on_grid)
