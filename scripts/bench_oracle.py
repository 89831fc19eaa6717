"""Time the physical bound (explorer.experiments.oracle) on the default plate and print JSON.

    python scripts/bench_oracle.py [--margin M]

Prints c_X (first sample and interpolated), the evaluations and the wall/CPU time of one
uncached search for the default targets (70, 80, 83, 90 %).
"""

import argparse
import json
import time

from explorer.experiments.oracle import oracle_from_config
from ugw_slam.core.config import Config

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--margin", type=float, default=None,
                        help="edge clearance of the path [m] (default ρ = 0.15)")
    args = parser.parse_args()
    wall, cpu = time.perf_counter(), time.process_time()
    bound = oracle_from_config(Config(), margin=args.margin)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(json.dumps({
        "plate": "1.7x1.0", "start": [0.2, 0.2],
        "margin_m": next(iter(bound.values())).margin,
        "bound": {f"c{round(t * 100)}": {"first_sample_m": round(o.distance_m, 4),
                                         "interpolated_m": round(o.distance_interpolated_m, 4),
                                         "evaluations": o.evaluations}
                  for t, o in bound.items()},
        "wall_s": round(wall, 2), "cpu_s": round(cpu, 2)}, indent=1))
