"""`ugw explore` on plates whose true propagation differs from the stated model, with and
without the online estimate (docs/results/propagation.md, "Online").

    python scripts/explore_mismatch.py --seeds 10000-10009 [--cases combined,matched]
        [--online both|yes|no] [--backend factor-graph] [--robot unicycle]

Prints one markdown row per (case, online on/off): runs, runs reaching 80 % coverage, the
median and worst final coverage, the closest approach to an edge, the worst corner error
(world frame), the worst error of the final A0 group velocity at the centre frequency, the
median distance and, with a pose backend, the median and worst ATE (world frame). Proposed
strategy, ground-truth poses and the particle robot unless told, defaults otherwise.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config
from ugw_slam.estimation.calibration import a0_group_velocity
from ugw_slam.evaluation.trajectory import max_corner_error
from ugw_slam.physics.propagation import PropagationParams

#: the truth of each case ([simulation] keys), the issue's mismatches
CASES: dict[str, dict[str, float]] = {
    "matched": {},
    "velocities -8 %": {"simulation.velocity_scale": 0.92},
    "velocities +8 %": {"simulation.velocity_scale": 1.08},
    "thickness 5 mm": {"simulation.thickness": 0.005},
    "thickness 7 mm": {"simulation.thickness": 0.007},
    "transducer +10 % (60 % bw)": {"simulation.transducer_center_shift": 0.1,
                               "simulation.transducer_bandwidth": 0.6},
    "attenuation 3 dB/m": {"simulation.attenuation_db_per_m": 3.0},
    "combined (-8 % and 5.2 mm)": {"simulation.velocity_scale": 0.92,
                                "simulation.thickness": 0.0052},
}


def seeds_of(text: str) -> list[int]:
    """"10000-10009" or "1,2,3" → the seeds."""
    if "-" in text:
        lo, hi = (int(x) for x in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(x) for x in text.split(",")]


def run_case(truth: dict[str, float], online: bool, seeds: list[int],
             setting: dict[str, object], each: bool = False) -> dict[str, float]:
    """The figures of one row over `seeds`; `setting`: further configuration keys; `each`:
    print every run's figures too."""
    rows = []
    for seed in tqdm(seeds, leave=False):
        cfg = Config().replace(**truth, **setting, seed=seed,
                               **{"propagation.online": online})
        start = time.perf_counter()
        r = run_exploration(cfg)
        sim = cfg.simulation
        true_cg = a0_group_velocity(cfg, PropagationParams(
            sim.velocity_scale, sim.thickness or cfg.plate.thickness))
        p = r.propagation or {}
        cg = p.get("a0_group_velocity_m_s", a0_group_velocity(cfg))
        corner = (max_corner_error(r.plate_estimate, r.plate_true)
                  if r.plate_estimate is not None else np.inf)
        ate = r.slam["ate_raw_m"] if r.slam else np.nan
        if each:
            tqdm.write(f"  seed {seed}: coverage {100 * r.coverage[-1]:.1f} %, closest "
                       f"{100 * r.min_edge_distance_m:.1f} cm, corner {100 * corner:.2f} cm, "
                       f"c_g {100 * (cg / true_cg - 1):+.2f} %, ATE {100 * ate:.2f} cm, "
                       f"{r.distance_m[-1]:.1f} m, {r.stopped_because}")
        rows.append((r.coverage[-1], r.min_edge_distance_m, corner, abs(cg / true_cg - 1),
                     r.distance_m[-1], time.perf_counter() - start, ate))
    a = np.array(rows)
    return {"runs": len(a), "c80": int(np.count_nonzero(a[:, 0] >= 0.8)),
            "coverage_median": float(np.median(a[:, 0])), "coverage_min": float(a[:, 0].min()),
            "min_edge": float(a[:, 1].min()), "corner_max": float(a[:, 2].max()),
            "corner_median": float(np.median(a[:, 2])), "cg_max": float(a[:, 3].max()),
            "distance_median": float(np.median(a[:, 4])), "wall_median": float(np.median(a[:, 5])),
            "ate_median": float(np.median(a[:, 6])), "ate_max": float(a[:, 6].max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="10000-10009", help="report seeds: A-B or A,B,C")
    parser.add_argument("--cases", default=",".join(CASES),
                        help=f"comma-separated, of: {', '.join(CASES)}")
    parser.add_argument("--online", choices=("both", "yes", "no"), default="both",
                        help="rows with the online estimate, without it (the stated model), "
                             "or both (default)")
    parser.add_argument("--backend", default="ground-truth",
                        help="backend.kind (default ground-truth: the tracker's poses)")
    parser.add_argument("--robot", default="particle", help="robot.kind (default particle)")
    parser.add_argument("--each", action="store_true", help="print every run's figures too")
    args = parser.parse_args()
    modes = {"both": (False, True), "yes": (True,), "no": (False,)}[args.online]
    seeds = seeds_of(args.seeds)
    setting = {"backend.kind": args.backend, "robot.kind": args.robot}
    print(f"seeds {args.seeds}; {args.backend} poses, {args.robot} robot, proposed")
    print("| truth | online | runs | ≥ 80 % | coverage median (min) | closest to an edge | "
          "corner error median / max | c_g error max | distance median | wall median | "
          "ATE median / max |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.cases.split(","):
        if name not in CASES:
            raise SystemExit(f"--cases: unknown case {name!r} (known: {', '.join(CASES)})")
        for online in modes:
            s = run_case(CASES[name], online, seeds, setting, args.each)
            print(f"| {name} | {'yes' if online else 'no'} | {s['runs']} | {s['c80']} | "
                  f"{100 * s['coverage_median']:.1f} % ({100 * s['coverage_min']:.1f} %) | "
                  f"{100 * s['min_edge']:.1f} cm | {100 * s['corner_median']:.2f} / "
                  f"{100 * s['corner_max']:.2f} cm | {100 * s['cg_max']:.2f} % | "
                  f"{s['distance_median']:.1f} m | {s['wall_median']:.1f} s | "
                  f"{100 * s['ate_median']:.2f} / {100 * s['ate_max']:.2f} cm |", flush=True)


if __name__ == "__main__":
    main()
