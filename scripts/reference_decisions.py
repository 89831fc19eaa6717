"""Record the decisions of a few reference runs, to keep a refactor free of behaviour changes.

Runs `ugw` through its command line (so the same script works before and after a redesign)
and writes one JSON digest of what each run decided: the sensor positions of every
measurement, the stop reason, the counts of replans and rejected echoes, the estimated plate
and, for `ugw process`, the estimated trajectory.

    python scripts/reference_decisions.py --out /tmp/before.json
    python scripts/reference_decisions.py --out /tmp/after.json --compare /tmp/before.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

SAMPLE = "datasets/sample_lawnmower/sample_lawnmower.h5"

#: name -> ugw arguments (the output directory is appended)
RUNS: dict[str, list[str]] = {
    "ground-truth": ["explore", "--seed", "0", "--no-gif"],
    "factor-graph": ["explore", "--seed", "0", "--backend", "factor-graph", "--no-gif"],
    "inplate": ["explore", "--seed", "1", "--grid", "inplate", "--no-gif"],
    "unicycle": ["explore", "--seed", "2", "--robot", "unicycle", "--no-gif"],
    "benchmark": ["benchmark", "--runs", "2", "--workers", "2", "--no-progress",
                  "--strategies", "proposed,closest,random,prior,pathgain"],
    "process-ground-truth": ["process", SAMPLE, "--no-figures"],
    "process-factor-graph": ["process", SAMPLE, "--backend", "factor-graph", "--no-figures"],
}

KEYS = ("stopped_because", "steps", "replans", "echoes_rejected", "unreachable_frontiers",
        "distance_m", "coverage", "min_edge_distance_m", "map_rebuilds", "landmark_reseeds")


def _rounded(value: Any, digits: int = 9) -> Any:
    if isinstance(value, float):
        return round(value, digits)
    if isinstance(value, list):
        return [_rounded(v, digits) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v, digits) for k, v in value.items()}
    return value


def _explore_digest(result: dict[str, Any]) -> dict[str, Any]:
    out = {k: result.get(k) for k in KEYS}
    out["sensor_xy"] = result["trace"]["sensor_xy"]
    out["plate_estimate"] = result["plate_estimate"]["corners"]
    return _rounded(out)


def _digest(name: str, out: Path) -> Any:
    if name == "benchmark":
        runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
        return _rounded([{k: v for k, v in run.items() if k != "wall_time_s"} for run in runs])
    result = json.loads((out / "result.json").read_text())
    if name.startswith("process"):
        keep = ("plate_estimate", "n_processed", "corner_error_m")
        digest = {k: result.get(k) for k in keep}
        tum = sorted(out.glob("*.tum"))
        digest["trajectory"] = tum[0].read_text() if tum else None
        return _rounded(digest)
    return _explore_digest(result)


def record(names: list[str]) -> dict[str, Any]:
    digests = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            out = Path(tmp) / name
            cmd = ["ugw", *RUNS[name], "--out", str(out)]
            print(" ".join(cmd), file=sys.stderr)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            digests[name] = _digest(name, out)
    return digests


def differences(before: Any, after: Any, where: str = "") -> list[str]:
    """Paths at which two digests differ (first difference per list)."""
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for key in sorted(set(before) | set(after)):
            out += differences(before.get(key), after.get(key), f"{where}.{key}")
        return out
    if isinstance(before, list) and isinstance(after, list):
        if len(before) != len(after):
            return [f"{where}: length {len(before)} -> {len(after)}"]
        for k, (b, a) in enumerate(zip(before, after, strict=True)):
            diff = differences(b, a, f"{where}[{k}]")
            if diff:
                return diff
        return []
    if before == after:
        return []
    if isinstance(before, str) and isinstance(after, str):
        k = next((i for i, (a, b) in enumerate(zip(before, after, strict=False)) if a != b),
                 min(len(before), len(after)))
        return [f"{where}: texts differ from character {k}: {before[k:k + 40]!r} -> "
                f"{after[k:k + 40]!r}"]
    return [f"{where}: {before!r} -> {after!r}"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="digest JSON to write")
    parser.add_argument("--compare", type=Path, help="an earlier digest to compare with")
    parser.add_argument("--runs", default=",".join(RUNS),
                        help=f"comma-separated, from {', '.join(RUNS)}")
    args = parser.parse_args()
    names = [n for n in args.runs.split(",") if n]
    unknown = sorted(set(names) - set(RUNS))
    if unknown:
        parser.error(f"--runs: unknown {', '.join(unknown)}")
    digests = record(names)
    args.out.write_text(json.dumps(digests, indent=1))
    if args.compare is None:
        return 0
    before = json.loads(args.compare.read_text())
    diff = differences({k: before.get(k) for k in names}, digests)
    for line in diff:
        print(line)
    print(f"{len(names)} reference runs, {len(diff)} differences")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
