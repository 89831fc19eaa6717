"""The files of a benchmark: result.json (the summary), runs.jsonl, table.md, table.csv and
coverage.png (explorer.experiments.benchmark computes what they hold).

table.md is for reading (c_X as "mean ± std"); table.csv is for spreadsheets: one number
per cell, mean and std in separate columns, an empty cell where there is none.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from explorer.experiments.benchmark import SAFETY_DISTANCE_M, BenchmarkResult
from explorer.experiments.campaign import RUNS_FILE, write_runs
from ugw_slam.io.results import write_result


def _pm(mean: float, std: float) -> str:
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.2f} ± {std:.2f}" if np.isfinite(std) else f"{mean:.2f}"


def _key(target: float) -> str:
    return f"c{round(target * 100)}"


def table_rows(result: BenchmarkResult) -> list[dict[str, str]]:
    """The table as rows of strings: strategies, the `oracle` row, thesis numbers beside."""
    source, thesis = result.thesis
    rows = []
    for name in result.strategies:
        s = result.summaries[name]
        row = {"method": name}
        for t in result.targets:
            row[f"{_key(t)} [m]"] = _pm(s.c[t].mean, s.c[t].std)
            row[f"{_key(t)} reached"] = f"{s.c[t].n_reached}/{s.c[t].n_runs}"
        for t in result.targets:
            ref = thesis.get(name, {}).get(t)
            row[f"thesis {_key(t)} [m]"] = "—" if ref is None else _pm(*ref)
        row["final coverage [%]"] = _pm(100 * s.final_coverage_mean, 100 * s.final_coverage_std)
        row["min edge distance [cm]"] = f"{100 * s.min_edge_distance_m:.1f}"
        row["source"] = source if name in thesis else "—"
        rows.append(row)
    if result.oracle:
        row = {"method": "oracle"}
        for t in result.targets:
            o = result.oracle.get(t)
            row[f"{_key(t)} [m]"] = ("not reached" if o is None or o.distance_m is None
                                     else f"{o.distance_m:.2f}")
            row[f"{_key(t)} reached"] = "—"
            row[f"thesis {_key(t)} [m]"] = "—"
        margin = next(iter(result.oracle.values())).margin
        row["final coverage [%]"] = "—"
        row["min edge distance [cm]"] = f"≥ {100 * margin:.1f}"
        row["source"] = "physical bound (explorer.experiments.oracle)"
        rows.append(row)
        if result.oracle_grid:
            grid = dict(row, method="oracle on the grid",
                        source="the bound's paths on the occupancy grid (grid_bounds)")
            for t in result.targets:
                c = result.oracle_grid.get(t)
                grid[f"{_key(t)} [m]"] = "not reached" if c is None else f"{c:.2f}"
            rows.append(grid)
    return rows


def _number(value: float | None) -> float | None:
    """A finite float, or None (an empty CSV cell)."""
    return None if value is None or not math.isfinite(value) else float(value)


def csv_rows(result: BenchmarkResult) -> list[dict[str, Any]]:
    """The table as numbers, one row per strategy and the `oracle` row (None: empty cell).

    Columns: method; per target X: cX_mean_m, cX_std_m (over the runs that reach X),
    cX_reached, cX_runs; per target: thesis_cX_mean_m, thesis_cX_std_m; final_coverage_mean,
    final_coverage_std (shares, 0–1); min_edge_distance_m; source. The oracle row holds its
    bound in cX_mean_m and the edge margin its paths keep in min_edge_distance_m.
    """
    source, thesis = result.thesis
    rows: list[dict[str, Any]] = []
    for name in result.strategies:
        s = result.summaries[name]
        row: dict[str, Any] = {"method": name}
        for t in result.targets:
            c = s.c[t]
            row.update({f"{_key(t)}_mean_m": _number(c.mean), f"{_key(t)}_std_m": _number(c.std),
                        f"{_key(t)}_reached": c.n_reached, f"{_key(t)}_runs": c.n_runs})
        for t in result.targets:
            mean, std = thesis.get(name, {}).get(t, (None, None))
            row.update({f"thesis_{_key(t)}_mean_m": mean, f"thesis_{_key(t)}_std_m": std})
        row.update({"final_coverage_mean": _number(s.final_coverage_mean),
                    "final_coverage_std": _number(s.final_coverage_std),
                    "min_edge_distance_m": _number(s.min_edge_distance_m),
                    "source": source if name in thesis else None})
        rows.append(row)
    if result.oracle:
        row = dict.fromkeys(rows[0], None)
        row["method"] = "oracle"
        for t in result.targets:
            o = result.oracle.get(t)
            row[f"{_key(t)}_mean_m"] = None if o is None else _number(o.distance_m)
        row["min_edge_distance_m"] = next(iter(result.oracle.values())).margin
        row["source"] = "physical bound (explorer.experiments.oracle)"
        rows.append(row)
        if result.oracle_grid:
            grid = dict(row, method="oracle on the grid",
                        source="the bound's paths on the occupancy grid (grid_bounds)")
            for t in result.targets:
                grid[f"{_key(t)}_mean_m"] = _number(result.oracle_grid.get(t))
            rows.append(grid)
    return rows


def table_markdown(result: BenchmarkResult) -> str:
    """table.md: one row per strategy and the `oracle` row (c_X as "mean ± std", the thesis'
    numbers beside), then the settings and the definitions."""
    rows = table_rows(result)
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(r[c] for c in cols) + " |" for r in rows]
    cfg = result.config
    resumed = (f" ({result.resumed} of the runs were done before --resume)"
               if result.resumed else "")
    notes = [
        "",
        f"{result.runs} runs per strategy (seeds {cfg.seed}–{cfg.seed + result.runs - 1}), grid "
        f"`{cfg.explorer.grid}`, robot `{cfg.robot.kind}`, backend `{cfg.backend.kind}`, "
        f"plate {cfg.plate.width:g}×{cfg.plate.height:g} m, start "
        f"({cfg.explorer.start_x:g}, {cfg.explorer.start_y:g}) m; executor "
        f"{result.executor}, wall time {result.wall_time_s:.1f} s{resumed}.",
        "c_X: travelled distance of the first measurement whose coverage reaches X, mean ± "
        "sample std over the runs that reach X ('reached' counts them).",
        f"Thesis columns: {result.thesis[0]}.",
        "oracle: shortest path from the start whose union of true nearest-edge disks "
        "(measurements every Δ, perfect echoes) reaches X.",
    ]
    if result.oracle_grid:
        notes.append("oracle on the grid: the first c_X at which the occupancy grid, fed the "
                     "true distances along the oracle's paths, reaches X (its ISM labels a "
                     "disk only where measurements overlap: what those paths give on the grid "
                     "the runs are scored on).")
    if result.unsafe_runs:
        notes.append(f"DEFECT: {len(result.unsafe_runs)} run(s) came closer than "
                     f"{100 * SAFETY_DISTANCE_M:g} cm to a true edge or left the plate.")
    return "\n".join(lines + notes) + "\n"


def table_csv(result: BenchmarkResult) -> str:
    rows = csv_rows(result)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def result_json(result: BenchmarkResult) -> dict[str, Any]:
    """result.json: the settings, the per-strategy table, bands, bound and thesis rows; every
    run's trace is in `runs_file` (runs.jsonl, one JSON object per line)."""
    source, thesis = result.thesis
    return {
        "strategies": list(result.strategies), "runs_per_strategy": result.runs,
        "seed": result.config.seed, "grid": result.config.explorer.grid,
        "executor": result.executor, "wall_time_s": result.wall_time_s,
        "resumed_runs": result.resumed, "targets": list(result.targets),
        "table": {s: result.summaries[s].to_json() for s in result.strategies},
        "oracle": {_key(t): o.to_json() for t, o in result.oracle.items()},
        "oracle_grid": {_key(t): c for t, c in result.oracle_grid.items()},
        "thesis": {"source": source,
                   "rows": {s: {_key(t): {"mean_m": m, "std_m": sd} for t, (m, sd) in row.items()}
                            for s, row in thesis.items()}},
        "bands": {s: b.to_json() for s, b in result.bands.items()},
        "unsafe_runs": [(r.strategy, r.seed) for r in result.unsafe_runs],
        "runs_file": RUNS_FILE,
    }


def write_outputs(result: BenchmarkResult, out: Path, figure_name: str = "coverage.png") -> None:
    """result.json (summary), runs.jsonl (every run, in (strategy, seed) order), table.md,
    table.csv and the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from explorer.experiments.plots_benchmark import plot_coverage_bands

    out.mkdir(parents=True, exist_ok=True)
    write_runs(out, (({}, r) for r in result.records))
    write_result(out / "result.json", result_json(result))
    (out / "table.md").write_text(table_markdown(result), encoding="utf-8")
    (out / "table.csv").write_text(table_csv(result), encoding="utf-8")
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    plot_coverage_bands(ax, result.bands, result.oracle)
    ax.set_title(f"{result.runs} runs per strategy, {result.config.explorer.grid} grid")
    fig.tight_layout()
    fig.savefig(out / figure_name, dpi=150)
    plt.close(fig)
