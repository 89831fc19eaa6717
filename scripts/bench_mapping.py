"""Mapping-layer timing at the default resolution (440×440 cells of 1 cm, 0.5° × 5 mm map).

Runs a lawn-mower path on the default 1.7 × 1.0 m plate with simulated observations
(computed beforehand, not timed), and prints one JSON line:
  update_ms     median ms of PlateMapper.update (beamforming map + occupancy grid + radius
                grid) for one measurement;
  rectangle_ms  median ms of the filtered rectangle estimate (mask F + eq. 3.5);
  *_inplate     the same with the ch. 4 grid (the DOA model reuses the estimate the caller
                computed after the previous update, as the exploration loop does);
  and the median of each component on its own.
Single-threaded BLAS; run on an otherwise idle core for meaningful numbers.

    python scripts/bench_mapping.py
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.core.geometry import Plate, plate_to_world  # noqa: E402
from ugw_slam.mapping.grid import GridSpec  # noqa: E402
from ugw_slam.mapping.mapper import PlateMapper, first_layout  # noqa: E402
from ugw_slam.sensing.observation import EchoObservation  # noqa: E402


def observations(cfg: Config, plate: Plate, path: np.ndarray,
                 seed: int) -> list[EchoObservation]:
    from ugw_slam.sensing.pipeline import SensingPipeline
    from ugw_slam.simulation.simulator import PulseEchoSimulator

    sim = PulseEchoSimulator.from_config(cfg, plate)
    pipe = SensingPipeline.from_config(cfg)
    rng = np.random.default_rng(seed)
    return [pipe.process(sim.measure(p, rng)) for p in path]


def timed(f: Callable[[], object]) -> float:
    t = time.perf_counter()
    f()
    return (time.perf_counter() - t) * 1e3


def run(kind: str, cfg: Config, spec: GridSpec, path: np.ndarray,
        obs: list[EchoObservation]) -> tuple[list[float], list[float]]:
    mapper = PlateMapper(cfg, spec, kind)
    t_update, t_rect = [], []
    for p, o in zip(path, obs, strict=True):
        t_update.append(timed(lambda p=p, o=o: mapper.update(p, o)))
        t_rect.append(timed(mapper.estimate))
    return t_update, t_rect


def components(cfg: Config, spec: GridSpec, path: np.ndarray,
               obs: list[EchoObservation]) -> dict[str, float]:
    occ = PlateMapper(cfg, spec, "occupancy")
    inp = PlateMapper(cfg, spec, "inplate")
    for p, o in zip(path, obs, strict=True):
        occ.update(p, o)
        inp.update(p, o)
    est = inp.estimate()
    edges = (est.r, est.theta)
    out: dict[str, list[float]] = {"beamforming_ms": [], "occupancy_ms": [], "inplate_ms": [],
                                   "radius_ms": []}
    for p, o in zip(path, obs, strict=True):
        if o.first_echo is None:
            continue
        out["beamforming_ms"].append(timed(
            lambda p=p, o=o: occ.beamforming.add(p, o.r_grid, o.envelope)))
        out["occupancy_ms"].append(timed(lambda p=p, o=o: occ.grid.update(p, o.first_echo)))
        out["inplate_ms"].append(timed(lambda p=p, o=o: inp.grid.update(p, o.first_echo,
                                                                         edges)))
        out["radius_ms"].append(timed(lambda p=p, o=o: occ.radius_grid.update(p, o.first_echo)))
    return {k: round(float(np.median(v)), 3) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = Config()
    pc = cfg.plate
    plate = Plate.rectangle(pc.width, pc.height, np.deg2rad(pc.angle_deg), (pc.x0, pc.y0))
    xs = np.arange(0.2, pc.width - 0.2 + 1e-9, 0.05)
    ys = np.arange(0.2, pc.height - 0.2 + 1e-9, 0.15)
    local = np.array([[x, y] for i, y in enumerate(ys) for x in (xs if i % 2 == 0 else xs[::-1])])
    path = plate_to_world(local, np.deg2rad(pc.angle_deg), (pc.x0, pc.y0))
    spec = first_layout(path[0], cfg.mapping.cell_size)
    obs = observations(cfg, plate, path, args.seed)
    upd, rect = run("occupancy", cfg, spec, path, obs)
    upd_i, rect_i = run("inplate", cfg, spec, path, obs)
    record = {"update_ms": round(float(np.median(upd)), 3),
              "rectangle_ms": round(float(np.median(rect)), 3),
              "update_ms_inplate": round(float(np.median(upd_i)), 3),
              "rectangle_ms_inplate": round(float(np.median(rect_i)), 3),
              **components(cfg, spec, path, obs),
              "grid_shape": list(spec.shape), "measurements": len(path)}
    print(json.dumps(record))


if __name__ == "__main__":
    main()
