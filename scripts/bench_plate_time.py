"""Time per measurement of the two `ugw explore` commands of issue 18, and their ratio.

    ugw explore --strategy pathgain                                    (default 1.7 × 1 m)
    ugw explore --plate 10x2.5 --start 0.4,0.4 --strategy pathgain    (10 × 2.5 m)

Each run is the command itself (`explorer.cli.main`, figures and GIF included), in its own
process, the two commands taking turns (default first and last). Per run: the wall time per
measurement as the issue measures it (result.json `wall_time_s` over `steps`) and the CPU
time of the same exploration per measurement; then the medians, their ratio big / default
(issue 18: ≤ 1.5), and each big run's ratio to the mean of the default runs just before and
after it (the load of a shared machine drifts). One JSON line per run, then a summary.

    python scripts/bench_plate_time.py --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

COMMANDS = {
    "default": ["explore", "--strategy", "pathgain"],
    "10x2.5": ["explore", "--plate", "10x2.5", "--start", "0.4,0.4", "--strategy", "pathgain"],
}


def one(args: list[str]) -> dict:
    """Run `ugw ARGS` in this process; the exploration's CPU time from a timer around
    `run_exploration`, the wall time and steps from its result.json."""
    import explorer.sim.run as run_module
    from explorer.cli.main import main as cli

    explore = run_module.run_exploration
    cpu: list[float] = []

    def timed(*a: Any, **k: Any) -> Any:
        c0 = time.process_time()
        try:
            return explore(*a, **k)
        finally:
            cpu.append(time.process_time() - c0)

    run_module.run_exploration = timed
    out = Path(args[args.index("--out") + 1])
    code = cli(args)
    result = json.loads((out / "result.json").read_text())
    n = max(int(result["steps"]), 1)
    return {"exit": code, "steps": result["steps"], "distance_m": result["distance_m"],
            "coverage": result["coverage"],
            "wall_ms": 1000 * result["wall_time_s"] / n, "cpu_ms": 1000 * cpu[0] / n}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each command (3)")
    parser.add_argument("--one", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(args.one)))
        return
    rows: dict[str, list[dict]] = {name: [] for name in COMMANDS}
    # default, big, default, big, …, default: each big run is set against the default runs
    # just before and after it (the machine's load drifts)
    order = [*(name for _ in range(args.repeats) for name in COMMANDS), "default"]
    with tempfile.TemporaryDirectory() as tmp:
        for n, name in enumerate(order):
            out = Path(tmp) / f"{name}-{n}"
            done = subprocess.run([sys.executable, __file__, "--one", *COMMANDS[name],
                                   "--out", str(out)], capture_output=True, text=True,
                                  check=True)
            row = json.loads(done.stdout.strip().splitlines()[-1])
            row.update(plate=name, run=n)
            rows[name].append(row)
            print(json.dumps({k: round(v, 3) if isinstance(v, float) else v
                              for k, v in row.items()}), flush=True)
    summary: dict[str, object] = {}
    for key in ("wall_ms", "cpu_ms"):
        small = [r[key] for r in rows["default"]]
        big = [r[key] for r in rows["10x2.5"]]
        pairs = [b / (0.5 * (small[i] + small[i + 1])) for i, b in enumerate(big)]
        summary[f"median_{key}"] = {"default": round(statistics.median(small), 2),
                                    "10x2.5": round(statistics.median(big), 2)}
        summary[f"ratio_{key[:-3]}"] = round(statistics.median(big) / statistics.median(small), 2)
        summary[f"ratio_{key[:-3]}_to_neighbours"] = [round(v, 2) for v in pairs]
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
