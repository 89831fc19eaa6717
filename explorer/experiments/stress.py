"""The fault-injection campaign behind `ugw stress` (beyond the thesis).

A cell is a fault scenario at one strength (explorer.sim.faults). Each cell runs every
strategy N times, seeds config.seed … config.seed + N − 1 (the same world as `ugw
benchmark`), with `FaultRun` as the run function: it builds the run, applies the scenario to
its configuration and its seams, and runs it. All cells' runs go through the benchmark's
executor at once (explorer.experiments.runs.execute: a spawn process pool with one BLAS
thread per worker), and with a `RunLog` each finished run is on disk at once
(explorer.experiments.campaign: Ctrl-C keeps it, `--resume` skips it). A run that raises
anything is caught inside the job and comes back as a `CrashedRun` (its trace so far, stop
reason "crash: <traceback>"), so one crash never stops the campaign; the crash is counted and
its text goes to crashes.log. `summarize` gives the table row of each scenario, strength and
strategy.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from explorer.experiments.benchmark import SAFETY_DISTANCE_M, check_jobs
from explorer.experiments.campaign import RUNS_FILE, RunLog, write_runs
from explorer.experiments.runs import Job, RunRecord, execute
from explorer.sim.faults import SCENARIOS, FaultWrap, configure, scenario
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.io.results import write_result

#: stop reason of a crashed run; its record carries "crash: <traceback>"
CRASH = "crash"
DEFAULT_STRATEGIES: tuple[str, ...] = ("proposed",)


@dataclass(frozen=True)
class Cell:
    """One scenario at one strength."""

    scenario: str
    strength: float

    @classmethod
    def parse(cls, text: str) -> Cell:
        """'name' (default strength) or 'name:strength'; ConfigError naming the bad part."""
        name, _, value = text.strip().partition(":")
        sc = scenario(name)
        return cls(name, sc.check(value) if value else sc.default)

    @property
    def label(self) -> str:
        return self.scenario if self.scenario == "none" else f"{self.scenario}:{self.strength:g}"


def all_cells() -> list[Cell]:
    """Every registered scenario at its default strength (the "none" baseline first)."""
    return [Cell(s.name, s.default) for s in SCENARIOS.values()]


@dataclass(frozen=True)
class CrashedRun:
    """What is left of a run that raised: its trace up to the crash and the traceback."""

    distance_m: list[float]
    coverage: list[float]
    error_coverage: list[float]
    min_edge_distance_m: float
    stopped_because: str
    steps: int


@dataclass(frozen=True)
class FaultRun:
    """The run function of one cell (picklable): `config` → result, never raises."""

    scenario: str
    strength: float

    def __call__(self, config: Config) -> Any:
        from explorer.sim.run import build, result_of

        run = None
        try:
            wrap = FaultWrap(self.scenario, self.strength, config.seed)
            run = build(configure(config, self.scenario, self.strength), wrap=wrap)
            return result_of(run, run.explorer.run())
        except Exception:  # noqa: BLE001 — a crash is counted by the campaign, never raised
            text = f"{CRASH}: {traceback.format_exc()}"
            if run is None:
                return CrashedRun([], [], [], float("nan"), text, 0)
            log, world = run.explorer.log, run.world
            return CrashedRun(list(log.distance_m), list(world.coverage),
                              list(world.error_coverage), float(world.min_edge), text,
                              len(log.distance_m))


@dataclass
class CellRuns:
    """The records of one cell, all strategies."""

    cell: Cell
    records: list[RunRecord]

    @property
    def run_time_s(self) -> float:
        """Sum of the cell's run times on their workers."""
        return float(sum(r.wall_time_s for r in self.records))


@dataclass
class Campaign:
    """Everything `write_outputs` needs."""

    config: Config
    strategies: tuple[str, ...]
    runs: int
    cells: list[CellRuns] = field(default_factory=list)
    wall_time_s: float = 0.0
    #: runs loaded from runs.jsonl by --resume (not run again in this session)
    resumed: int = 0

    def rows(self) -> list[dict[str, Any]]:
        return [summarize(c.cell, s, c.records) for c in self.cells for s in self.strategies]

    def crashes(self) -> list[tuple[Cell, RunRecord]]:
        return [(c.cell, r) for c in self.cells for r in c.records if is_crash(r)]


def is_crash(record: RunRecord) -> bool:
    return record.stopped_because.startswith(f"{CRASH}:")


def stress_jobs(cells: Sequence[Cell], strategies: Sequence[str], runs: int,
                first_seed: int) -> list[Job]:
    """Every cell × strategy × seed, in that order, tagged with the cell."""
    return [Job(name, first_seed + k, FaultRun(cell.scenario, cell.strength),
                (("scenario", cell.scenario), ("strength", cell.strength)))
            for cell in cells for name in strategies for k in range(runs)]


def run_campaign(config: Config, cells: Sequence[Cell], strategies: Sequence[str],
                 runs: int, *, workers: int | None = None, progress: bool = True,
                 log: RunLog | None = None) -> Campaign:
    """Run every cell × strategy × seed (see module docstring); only `log` is written to.

    With `log`, every finished run is appended to it at once and the runs it already holds
    are not run again. The progress bar counts the runs of all cells.
    """
    if not cells:
        raise ConfigError("--scenarios: need at least one scenario")
    strategies = tuple(dict.fromkeys(strategies))
    check_jobs(strategies, runs, workers)
    t0 = time.perf_counter()
    jobs = stress_jobs(cells, strategies, runs, config.seed)
    resumed = 0 if log is None else sum(job.key in log.done for job in jobs)
    records = execute(config, jobs, done=None if log is None else log.done,
                      on_record=None if log is None else log.append, workers=workers,
                      progress=progress, desc="stress")
    per_cell = len(strategies) * runs
    return Campaign(config, strategies, runs,
                    [CellRuns(cell, records[k * per_cell:(k + 1) * per_cell])
                     for k, cell in enumerate(cells)],
                    time.perf_counter() - t0, resumed)


def summarize(cell: Cell, strategy: str, records: Sequence[RunRecord]) -> dict[str, Any]:
    """The result.json row of one cell and strategy.

    Per (scenario, strength, strategy) the row holds: runs, crashes, margin_violations (runs
    whose smallest true sensor-to-edge distance is below SAFETY_DISTANCE_M = 5 cm), the
    smallest such distance over the runs, the median final coverage and error coverage, and
    how the runs ended ({stop reason: count}, "crash" for crashes).
    """
    rows = [r for r in records if r.strategy == strategy]
    ended: dict[str, int] = {}
    for r in rows:
        reason = CRASH if is_crash(r) else r.stopped_because
        ended[reason] = ended.get(reason, 0) + 1
    edge = np.array([r.min_edge_distance_m for r in rows], dtype=float)
    edge = edge[np.isfinite(edge)]
    final_err = [r.error_coverage[-1] if r.error_coverage else 0.0 for r in rows]
    return {
        "scenario": cell.scenario, "strength": cell.strength, "strategy": strategy,
        "runs": len(rows), "crashes": sum(is_crash(r) for r in rows),
        "margin_violations": int(np.count_nonzero(edge < SAFETY_DISTANCE_M)),
        "min_edge_distance_m": float(edge.min()) if edge.size else None,
        "coverage": float(np.median([r.final_coverage for r in rows])) if rows else None,
        "error_coverage": float(np.median(final_err)) if rows else None,
        "ended": dict(sorted(ended.items())),
    }


def table_markdown(campaign: Campaign) -> str:
    """The rows as a markdown table (distances in cm, coverage in %), with the settings."""
    cols = ["scenario", "strength", "strategy", "runs", "crashes", "margin viol.",
            "min edge [cm]", "coverage [%]", "error cov. [%]", "ended"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in campaign.rows():
        unit = SCENARIOS[row["scenario"]].unit
        edge, cov, err = row["min_edge_distance_m"], row["coverage"], row["error_coverage"]
        cells = [row["scenario"], "—" if row["scenario"] == "none"
                 else f"{row['strength']:g} ({unit})", row["strategy"], str(row["runs"]),
                 str(row["crashes"]), str(row["margin_violations"]),
                 "—" if edge is None else f"{100 * edge:.1f}",
                 "—" if cov is None else f"{100 * cov:.1f}",
                 "—" if err is None else f"{100 * err:.2f}",
                 ", ".join(f"{k} {v}" for k, v in row["ended"].items())]
        lines.append("| " + " | ".join(cells) + " |")
    cfg = campaign.config
    resumed = (f" ({campaign.resumed} of the runs were done before --resume)"
               if campaign.resumed else "")
    lines += ["", f"{campaign.runs} runs per scenario and strategy (seeds {cfg.seed}–"
              f"{cfg.seed + campaign.runs - 1}), grid `{cfg.explorer.grid}`, robot "
              f"`{cfg.robot.kind}`, backend `{cfg.backend.kind}`, plate "
              f"{cfg.plate.width:g}×{cfg.plate.height:g} m, start ({cfg.explorer.start_x:g}, "
              f"{cfg.explorer.start_y:g}) m; wall time {campaign.wall_time_s:.0f} s{resumed}.",
              f"margin viol.: runs whose smallest true sensor-to-edge distance is below "
              f"{100 * SAFETY_DISTANCE_M:g} cm; coverage and error coverage: medians of the "
              "final values."]
    return "\n".join(lines) + "\n"


def _run_json(cell: Cell, record: RunRecord) -> dict[str, Any]:
    return {"scenario": cell.scenario, "strength": cell.strength,
            "strategy": record.strategy, "seed": record.seed,
            "min_edge_distance_m": record.min_edge_distance_m,
            "coverage": record.final_coverage,
            "error_coverage": record.error_coverage[-1] if record.error_coverage else 0.0,
            "distance_m": record.distance_m[-1] if record.distance_m else 0.0,
            "steps": record.steps,
            "stopped_because": CRASH if is_crash(record) else record.stopped_because,
            "wall_time_s": round(record.wall_time_s, 3)}


def write_outputs(campaign: Campaign, out: Path) -> None:
    """result.json (the rows, the settings and every run's outcome), runs.jsonl (every run
    with its trace, in job order), table.md, crashes.log (one block per crashed run, empty
    when none) and stress.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from explorer.experiments.plots_stress import plot_coverage, plot_min_edge

    out.mkdir(parents=True, exist_ok=True)
    rows = campaign.rows()
    write_runs(out, [({"scenario": c.cell.scenario, "strength": c.cell.strength}, r)
                     for c in campaign.cells for r in c.records])
    write_result(out / "result.json", {
        "runs_per_cell": campaign.runs, "strategies": list(campaign.strategies),
        "seed": campaign.config.seed, "safety_distance_m": SAFETY_DISTANCE_M,
        "wall_time_s": campaign.wall_time_s, "resumed_runs": campaign.resumed,
        "cells": [{"scenario": c.cell.scenario, "strength": c.cell.strength,
                   "unit": SCENARIOS[c.cell.scenario].unit,
                   "run_time_s": c.run_time_s} for c in campaign.cells],
        "rows": rows,
        "runs": [_run_json(c.cell, r) for c in campaign.cells for r in c.records],
        "runs_file": RUNS_FILE})
    (out / "table.md").write_text(table_markdown(campaign), encoding="utf-8")
    (out / "crashes.log").write_text(
        "".join(f"== {cell.label} {r.strategy} seed {r.seed}\n"
                f"{r.stopped_because.partition(':')[2].strip()}\n\n"
                for cell, r in campaign.crashes()), encoding="utf-8")
    labels = [c.cell.label for c in campaign.cells]
    edges = {s: [[r.min_edge_distance_m for r in c.records if r.strategy == s]
                 for c in campaign.cells] for s in campaign.strategies}
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 0.45 * len(labels) + 2.0), sharey=True)
    plot_min_edge(axes[0], labels, edges, SAFETY_DISTANCE_M)
    plot_coverage(axes[1], labels, {s: [r["coverage"] for r in rows if r["strategy"] == s]
                                    for s in campaign.strategies})
    fig.suptitle(f"ugw stress: {campaign.runs} runs per scenario and strategy")
    fig.tight_layout()
    fig.savefig(out / "stress.png", dpi=120)
    plt.close(fig)
