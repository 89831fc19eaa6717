"""Shared by the reproduce_table_*.py scripts: run `ugw benchmark`, copy the results to docs.

The full run output (runs.jsonl with every trace) stays in runs/<name>/; the table
(table.md, table.csv), the summary (result.json), the configuration and the figure are
copied to docs/results/<name>/, which is committed.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from explorer.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def reproduce(name: str, grid: str, figure: str, argv: list[str]) -> int:
    """`ugw benchmark --grid GRID --out runs/NAME --overwrite [argv...]`, then copy into
    docs/results/NAME."""
    out = ROOT / "runs" / name
    code = main(["benchmark", "--grid", grid, "--out", str(out), "--overwrite", *argv])
    if code != 0:
        return code
    dest = ROOT / "docs" / "results" / name
    dest.mkdir(parents=True, exist_ok=True)
    for item in ("table.md", "table.csv", "result.json", "config.toml"):
        shutil.copy2(out / item, dest / item)
    shutil.copy2(out / "coverage.png", dest / figure)
    print(f"copied table, summary, config and {figure} to {dest}")
    return 0


if __name__ == "__main__":
    sys.exit("run reproduce_table_3_2.py or reproduce_table_4_1.py")
