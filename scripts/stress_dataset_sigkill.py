"""Crash-safety stress test of DatasetWriter: SIGKILL a recorder at random moments, N times.

Each run starts a subprocess appending 2000-sample records as fast as it can, kills it with
SIGKILL after a random number of flushed records plus a random delay, and checks that
read_dataset returns every record reported flushed (at most one more), with its content.
Prints JSON: runs, failures, and the records read per run.

    python scripts/stress_dataset_sigkill.py --runs 100 --seed 11
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ugw_slam.core.errors import DatasetError
from ugw_slam.io.dataset import read_dataset

RECORDER = """
import sys
import numpy as np
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter
from ugw_slam.io.measurement import Measurement
meta = DatasetMeta(1.25e6, 100e3, 2, 0.006, "steel", (0.32, 0.0))
with DatasetWriter(sys.argv[1], meta, np.ones(5), n_samples=2000) as w:
    i = 0
    while True:
        w.append(Measurement(float(i), np.full(2000, i, np.float32), pose=[i, -i, 0.0]))
        print(i, flush=True)
        i += 1
"""


def one_run(path: Path, rng: random.Random) -> tuple[int, int, str]:
    """(flushed, read back, problem or "")."""
    proc = subprocess.Popen([sys.executable, "-c", RECORDER, str(path)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    target, last = rng.randint(1, 200), -1
    while last < target:
        last = int(proc.stdout.readline())
    time.sleep(rng.random() * 0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    rest = proc.stdout.read().split()
    proc.stdout.close()
    flushed = (int(rest[-1]) if rest else last) + 1
    try:
        ds = read_dataset(path)
    except DatasetError as exc:
        return flushed, -1, str(exc)
    idx = np.arange(len(ds), dtype=float)
    good = (flushed <= len(ds) <= flushed + 1 and np.array_equal(ds.time, idx)
            and np.array_equal(ds.signal[:, 0], idx) and np.array_equal(ds.pose[:, 0], idx))
    return flushed, len(ds), "" if good else "missing or wrong records"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--seed", type=int, default=11)
    args = p.parse_args()
    rng = random.Random(args.seed)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            path = Path(tmp) / f"run{k}.h5"
            results.append(one_run(path, rng))
            path.unlink()
    failures = [r for r in results if r[2]]
    print(json.dumps({"runs": args.runs, "failures": len(failures),
                      "problems": [r[2] for r in failures],
                      "flushed_vs_read": [r[:2] for r in results]}))


if __name__ == "__main__":
    main()
