"""Time one replan of the explorer at the default resolution (target ≤ 10 ms).

A replan is GetFrontier + ValidPoints + the proposed utility over every valid candidate
(Algorithm 2), on the grids of a real run stopped after 2 m of travel. Prints one JSON line:
{"replan_ms": median, ...} with the valid-frontier count and, for information, the median
cost of the safe path to the chosen goal (motion).
"""

from __future__ import annotations

import json
import time

import numpy as np

from explorer.planning.frontiers import extract_frontiers
from explorer.planning.motion import plan_path
from explorer.planning.strategies import PlanningContext
from explorer.sim.run import build
from ugw_slam.core.config import Config


def main(repeats: int = 50) -> None:
    config = Config().replace(**{"explorer.max_distance": 2.0})
    run = build(config)
    run.explorer.run()
    mapper, spec, ex = run.maps.mapper, run.maps.spec, config.explorer
    planner, sensor = run.planner, run.localizer.sensor_xy
    plate = mapper.estimate().plate
    rng = np.random.default_rng(0)

    def replan() -> tuple[int, np.ndarray]:
        probability = mapper.grid.probability          # recomputed, as after an update
        fr = extract_frontiers(mapper.in_plate, mapper.radius, spec, ex.rho,
                               ~mapper.in_plate & (probability <= ex.outside_threshold))
        ctx = PlanningContext(fr.xy[fr.valid], sensor, probability, spec, plate)
        k = planner.strategy.choose(ctx, rng)
        return fr.n_valid, ctx.candidates[k]

    def timed(fn) -> float:
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return 1e3 * float(np.median(times))

    n_valid, goal = replan()
    safe = planner.safe(sensor)
    out = {
        "replan_ms": round(timed(replan), 3),
        "valid_frontiers": n_valid,
        "path_ms": round(timed(lambda: plan_path(safe, spec, sensor, goal,
                                                 tail=planner.margin + 3 * spec.cell)), 3),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
