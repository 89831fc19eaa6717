"""Summarise `ugw benchmark` outputs of several configurations: one table, one c80 figure.

    python scripts/planner_summary.py --out docs/results/planner \
        "default=docs/results/table_3_2" "in-plate grid=docs/results/table_4_1" \
        "unicycle=docs/results/planner/unicycle" ...

Each LABEL=DIR names a benchmark output folder holding result.json. Writes OUT/summary.md
(c70 / c80 mean ± std, runs reaching 80 %, closest approach to an edge, per configuration
and strategy) and OUT/c80.png (c80 per configuration, with the oracle bound where the
benchmark computed one). Only the strategies given by --strategies are shown.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(spec: str) -> tuple[str, dict[str, Any]]:
    """LABEL=DIR → (label, the summary in DIR/result.json); SystemExit naming a bad one."""
    label, sep, folder = spec.partition("=")
    path = Path(folder) / "result.json"
    if not sep or not label:
        raise SystemExit(f"{spec!r}: expected LABEL=DIR")
    try:
        return label, json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SystemExit(f"{path}: cannot read the benchmark summary ({exc})") from None


def cell(stat: dict[str, Any]) -> str:
    """'mean ± std' of one c_X entry, with the reached count when not every run reached."""
    if not stat["n_reached"]:
        return "—"
    text = f"{stat['mean_m']:.2f}"
    if stat["n_reached"] > 1 and stat["std_m"] is not None:
        text += f" ± {stat['std_m']:.2f}"
    if stat["n_reached"] < stat["n_runs"]:
        text += f" ({stat['n_reached']}/{stat['n_runs']})"
    return text


def table(rows: list[tuple[str, dict[str, Any]]], strategies: list[str]) -> str:
    lines = ["| configuration | strategy | runs | c70 [m] | c80 [m] | reach 80 % | min edge [cm] |",
             "|---|---|---|---|---|---|---|"]
    for label, summary in rows:
        for name in strategies:
            row = summary["table"].get(name)
            if row is None:
                continue
            c70, c80 = row["c"]["c70"], row["c"]["c80"]
            lines.append(f"| {label} | {name} | {row['n_runs']} | {cell(c70)} | {cell(c80)} | "
                         f"{c80['n_reached']}/{c80['n_runs']} | "
                         f"{100 * row['min_edge_distance_m']:.1f} |")
        oracle = summary.get("oracle") or {}
        if "c80" in oracle:
            lines.append(f"| {label} | oracle bound | — | {oracle['c70']['distance_m']:.2f} | "
                         f"{oracle['c80']['distance_m']:.2f} | — | — |")
    return "\n".join(lines) + "\n"


def figure(rows: list[tuple[str, dict[str, Any]]], strategies: list[str], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.2))
    width = 0.8 / len(strategies)
    x = np.arange(len(rows))
    for k, name in enumerate(strategies):
        stats = [summary["table"].get(name, {}).get("c", {}).get("c80") for _, summary in rows]
        mean = [s["mean_m"] if s and s["n_reached"] else np.nan for s in stats]
        std = [(s["std_m"] or 0.0) if s and s["n_reached"] else 0.0 for s in stats]
        ax.bar(x + (k - (len(strategies) - 1) / 2) * width, mean, width, yerr=std, capsize=3,
               label=name)
    bound = [(summary.get("oracle") or {}).get("c80", {}).get("distance_m", np.nan)
             for _, summary in rows]
    ax.hlines(bound, x - 0.45, x + 0.45, colors="k", linestyles="--", label="oracle bound")
    ax.set_xticks(x, [label for label, _ in rows])
    ax.set_ylabel("c80: travel to 80 % coverage [m]")
    ax.set_title("Travel to 80 % coverage, mean ± std over the runs that reach it")
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("benchmarks", nargs="+", metavar="LABEL=DIR")
    ap.add_argument("--strategies", default="pathgain,proposed")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    rows = [load(spec) for spec in args.benchmarks]
    strategies = [s for s in args.strategies.split(",") if s]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.md").write_text(table(rows, strategies))
    figure(rows, strategies, args.out / "c80.png")
    print(f"wrote {args.out / 'summary.md'} and {args.out / 'c80.png'}")


if __name__ == "__main__":
    main()
