"""Corner and A0 group-velocity error of `ugw process` when the true propagation differs from
what the dataset states, with and without the estimation (docs/results/propagation.md).

Per case (a set of [simulation] truth keys) and seed: simulate a dataset whose file states
the nominal plate (`ugw simulate-dataset`), process it with `--no-calibrate` and with the
estimation (the default), and print one JSON line: the largest corner error of both, the
estimated A0 group velocity at the centre frequency with its standard error against the
truth, the estimated parameters and the estimation's wall time. `--table FILE.md` also
writes the summary table (median and worst per case).

Paths: ``lawnmower`` (the `ugw simulate-dataset` default: default plate, 20 cm margin,
15 cm rows, 2 cm steps, 1.25 MHz), ``sample`` (the shipped sample's settings:
datasets/sample_lawnmower/config.toml, 30 cm rows, 2.5 cm steps, 500 kHz, a rotated plate)
and ``explore`` (the sensor path of `ugw explore --seed S` with the matched model, then
recorded afresh with the case's truth). Tune on seeds 0-9999, report on seeds >= 10000.

    python scripts/propagation_accuracy.py --seeds 10000-10009 --path lawnmower
    python scripts/propagation_accuracy.py --seeds 0-2 --cases v-8,t5.0 --set simulation.snr_db=15
    python scripts/propagation_accuracy.py --from-jsonl a.jsonl b.jsonl --figure errors.png
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.offline import process_dataset  # noqa: E402
from ugw_slam.physics.propagation import PropagationModel  # noqa: E402
from ugw_slam.simulation.dataset import simulate_dataset  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_CONFIG = ROOT / "datasets" / "sample_lawnmower" / "config.toml"
S = "simulation."
BAND = {S + "transducer_bandwidth": 0.6}
#: case -> [simulation] truth keys (the file always states the nominal plate)
CASES: dict[str, dict[str, float]] = {
    "matched": {},
    "v-8": {S + "velocity_scale": 0.92}, "v-4": {S + "velocity_scale": 0.96},
    "v+4": {S + "velocity_scale": 1.04}, "v+8": {S + "velocity_scale": 1.08},
    "t5.0": {S + "thickness": 0.005}, "t5.5": {S + "thickness": 0.0055},
    "t6.5": {S + "thickness": 0.0065}, "t7.0": {S + "thickness": 0.007},
    "fc-10": {S + "transducer_center_shift": -0.1, **BAND},
    "fc+10": {S + "transducer_center_shift": 0.1, **BAND},
    "att1.5": {S + "attenuation_db_per_m": 1.5}, "att3": {S + "attenuation_db_per_m": 3.0},
    "mix-": {S + "velocity_scale": 0.92, S + "thickness": 0.005,
             S + "transducer_center_shift": -0.1, **BAND, S + "attenuation_db_per_m": 3.0},
    "mix+": {S + "velocity_scale": 1.08, S + "thickness": 0.007,
             S + "transducer_center_shift": 0.1, **BAND, S + "attenuation_db_per_m": 3.0},
    "mix-explore": {S + "velocity_scale": 0.92, S + "thickness": 0.0052},
}


def true_a0_group_velocity(config: Config) -> float:
    """The simulated truth's A0 group velocity at signal.center_frequency [m/s]."""
    model = PropagationModel.from_config(config, weights="simulation")
    return float(model.group_velocity("A0", config.signal.center_frequency))


def base_config(path: str, seed: int, overrides: dict[str, object]) -> Config:
    cfg = Config.from_toml(SAMPLE_CONFIG) if path == "sample" else Config()
    return cfg.replace(**overrides, seed=seed)


def explore_result(seed: int, folder: Path) -> Path:
    """result.json of `ugw explore --seed SEED` (matched model), made once per seed."""
    target = folder / f"explore_{seed}.json"
    if not target.exists():
        from explorer.sim.run import run_exploration
        from ugw_slam.io.results import write_json

        write_json(target, run_exploration(Config().replace(seed=seed)).to_json())
    return target


def run_case(name: str, seed: int, path: str, folder: Path,
             overrides: dict[str, object]) -> dict[str, object]:
    """Simulate, process both ways, and return the JSON record of one case and seed."""
    cfg = base_config(path, seed, {**overrides, **CASES[name]})
    h5 = folder / f"{name}_{seed}.h5"
    if path == "sample":
        simulate_dataset(cfg, h5, spacing=0.3, step=0.025, overwrite=True)
    elif path == "explore":
        simulate_dataset(cfg, h5, path="explore", explore_result=explore_result(seed, folder),
                         overwrite=True)
    else:
        simulate_dataset(cfg, h5, overwrite=True)
    stated = process_dataset(h5, calibrate=False)
    t0 = time.perf_counter()
    est = process_dataset(h5)
    wall = time.perf_counter() - t0
    h5.unlink()
    p = est.to_json()["propagation"]
    truth = true_a0_group_velocity(cfg)
    cg, sigma = p["a0_group_velocity_m_s"], p["a0_group_velocity_sigma_m_s"]
    sim = cfg.simulation
    return {
        "case": name, "seed": seed, "path": path, "n_measurements": est.n_processed,
        "corner_error_stated_m": stated.corner_error, "corner_error_m": est.corner_error,
        "true_a0_group_velocity_m_s": truth, "a0_group_velocity_m_s": cg,
        "a0_group_velocity_sigma_m_s": sigma,
        "a0_error_stated": stated.to_json()["propagation"]["a0_group_velocity_m_s"] / truth - 1,
        "a0_error": cg / truth - 1, "a0_z": (cg - truth) / sigma if sigma else None,
        "true_thickness_m": sim.thickness or cfg.plate.thickness,
        **{k: p[k] for k in ("calibrated", "skipped_because", "velocity_scale",
                             "final_distance_scale",
                             "velocity_scale_sigma", "thickness_m", "thickness_sigma_m",
                             "transducer_center_shift", "transducer_bandwidth",
                             "attenuation_db_per_m", "attenuation_sigma_db_per_m",
                             "distance_scale", "distance_scale_sigma", "passes", "kept",
                             "wall_time_s")},
        "process_wall_time_s": wall,
    }


def table(rows: list[dict[str, object]]) -> str:
    """Markdown: per case, the median and worst corner error (stated / estimated) and the
    worst |A0 group-velocity error| (stated / estimated), with the median σ."""
    lines = ["| path | case | runs | corner stated, median / worst [cm] | corner estimated, "
             "median / worst [cm] | A0 c_g error stated | A0 c_g error estimated, worst | "
             "median σ(c_g) |", "|---|---|---|---|---|---|---|---|"]
    keys = sorted({(str(r["path"]), str(r["case"])) for r in rows},
                  key=lambda k: (k[0], list(CASES).index(k[1])))
    for path, case in keys:
        sel = [r for r in rows if r["path"] == path and r["case"] == case]
        cs = 100 * np.array([r["corner_error_stated_m"] for r in sel], dtype=float)
        ce = 100 * np.array([r["corner_error_m"] for r in sel], dtype=float)
        es = 100 * np.array([r["a0_error_stated"] for r in sel], dtype=float)
        ee = 100 * np.array([r["a0_error"] for r in sel], dtype=float)
        sg = np.array([r["a0_group_velocity_sigma_m_s"] or np.nan for r in sel], dtype=float)
        tv = np.array([r["true_a0_group_velocity_m_s"] for r in sel], dtype=float)
        lines.append(
            f"| {path} | {case} | {len(sel)} | {np.median(cs):.2f} / {cs.max():.2f} | "
            f"{np.median(ce):.2f} / {ce.max():.2f} | {es[np.argmax(np.abs(es))]:+.2f} % | "
            f"{ee[np.argmax(np.abs(ee))]:+.2f} % | {100 * np.nanmedian(sg / tv):.2f} % |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict[str, object]], out: Path) -> None:
    """Per path and case: the corner error with the stated and the estimated model (worst of
    the seeds, bars; each seed, dots), and the A0 group-velocity error of the estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = [p for p in ("lawnmower", "sample", "explore") if any(r["path"] == p for r in rows)]
    fig, axes = plt.subplots(2, len(paths), figsize=(6.5 * len(paths), 8), squeeze=False,
                             sharey="row")
    for col, path in enumerate(paths):
        cases = [c for c in CASES if any(r["path"] == path and r["case"] == c for r in rows)]
        x = np.arange(len(cases))
        a, b = axes[0, col], axes[1, col]
        for dx, key, label, color in ((-0.2, "corner_error_stated_m", "stated model", "C3"),
                                      (0.2, "corner_error_m", "estimated model", "C0")):
            per = [[100 * float(r[key]) for r in rows if r["path"] == path and r["case"] == c]
                   for c in cases]
            a.bar(x + dx, [max(v) for v in per], 0.4, color=color, alpha=0.45,
                  label=f"{label} (worst)")
            for i, v in enumerate(per):
                a.plot(np.full(len(v), i + dx), v, ".", color=color, ms=4)
        a.axhline(1.5, color="k", ls="--", lw=1, label="1.5 cm")
        a.set_yscale("log")
        seeds = len({r["seed"] for r in rows if r["path"] == path})
        a.set(ylabel="largest corner error [cm]",
              title=f"{path} path: corner error ({seeds} seeds)")
        a.set_xticks(x, cases, rotation=45, ha="right")
        a.legend(fontsize=8, loc="upper right")
        for i, c in enumerate(cases):
            e = [100 * float(r["a0_error"]) for r in rows if r["path"] == path and r["case"] == c]
            b.plot(np.full(len(e), i), e, "o", color="C0", ms=4)
        b.axhspan(-1.0, 1.0, color="C2", alpha=0.12, label="± 1 %")
        b.axhline(0.0, color="k", lw=0.8)
        b.set(ylabel="estimated / true A0 group velocity − 1 [%]",
              title=f"{path} path: A0 group velocity at f_c, estimate")
        b.set_xticks(x, cases, rotation=45, ha="right")
        b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def seeds_of(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-2", help="seed range A-B (report: >= 10000)")
    parser.add_argument("--path", default="lawnmower", choices=("lawnmower", "sample",
                                                                "explore"))
    parser.add_argument("--cases", default=",".join(CASES),
                        help=f"comma-separated cases (default all: {', '.join(CASES)})")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a config value for every case, e.g. "
                             "simulation.snr_db=15")
    parser.add_argument("--table", type=Path, default=None, metavar="FILE.md")
    parser.add_argument("--jsonl", type=Path, default=None, metavar="FILE.jsonl",
                        help="also append every record to this file")
    parser.add_argument("--figure", type=Path, default=None, metavar="FILE.png",
                        help="also draw the corner and velocity errors per case")
    parser.add_argument("--from-jsonl", type=Path, nargs="+", default=None,
                        metavar="FILE.jsonl", help="table and figure of earlier records "
                                                   "instead of new runs")
    args = parser.parse_args(argv)
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = tomllib.loads(f"v = {value}")["v"]
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {', '.join(unknown)} (known: {', '.join(CASES)})")
    rows: list[dict[str, object]] = []
    if args.from_jsonl:
        rows = [json.loads(line) for f in args.from_jsonl
                for line in f.read_text(encoding="utf-8").splitlines() if line.strip()]
        cases = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds_of(args.seeds) if cases else []:
            for name in cases:
                row = run_case(name, seed, args.path, Path(tmp), overrides)
                rows.append(row)
                line = json.dumps(row)
                print(line, flush=True)
                if args.jsonl is not None:
                    with args.jsonl.open("a", encoding="utf-8") as f:
                        f.write(line + "\n")
    if args.table is not None:
        args.table.write_text(table(rows), encoding="utf-8")
    if args.figure is not None:
        figure(rows, args.figure)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
