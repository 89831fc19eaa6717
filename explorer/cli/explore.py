"""`ugw explore`: one autonomous exploration in simulation (the project's main job).

Writes result.json (docs/result-format.md, world frame), config.toml (by run_command), Fig.-3.10
snapshots (snapshot_stepNNNN.png), exploration.gif, history.h5 (every measurement and the grid
after every replan, for `ugw export`: explorer.experiments.history), the estimated robot
trajectory as a TUM file (trajectory.tum: the tracker poses, or a SLAM backend's final ones;
time stamp = measurement index × explorer.measure_step / robot.max_speed), and prints a
short summary. With a SLAM backend (--backend factor-graph | ekf | dead-reckoning) it also
writes the true one (trajectory_true.tum), e.g. for `evo_ape tum trajectory_true.tum
trajectory.tum`. Ctrl-C stops the run: what was done is written as
above, with stopped_because "interrupted", and the exit code is 130; a run that ends
unsafe or faulted exits with 3 (explorer.cli.common). `--view` and `--save-view FILE.rrd`
show the run in the Rerun viewer (docs/viewer.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from explorer.cli.options import (
    add_view_arguments,
    add_world_arguments,
    open_viewer,
    registered,
    world_overrides,
)
from ugw_slam.core.config import Config

NAME = "explore"
HELP = "autonomous frontier exploration of a simulated plate (writes result.json, figures)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_world_arguments(parser)
    parser.add_argument("--strategy", choices=registered("strategy"),
                        help="goal selection (default proposed)")
    parser.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    add_view_arguments(parser)


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out = world_overrides(args)
    if args.strategy is not None:
        out["explorer.strategy"] = args.strategy
    return out


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.cli.common import EXIT_OK, exit_code, write_result
    from explorer.experiments.history import HISTORY_FILE, HistoryWriter, read_trajectory
    from explorer.experiments.plots import FrameRecorder, save_snapshots, write_gif
    from explorer.sim.robot import make_robot
    from explorer.sim.run import run_exploration

    recorder = FrameRecorder.for_run(config)
    viewer = open_viewer(args, NAME)
    states = []
    history = HistoryWriter(out / HISTORY_FILE, config,
                            make_robot(config.robot, (0.0, 0.0)).sensor_offset, NAME)

    def observe(state: Any) -> None:
        if not states:
            states.append(state)
        recorder(state)
        history(state)
        if viewer is not None:
            viewer(state)

    t0 = time.perf_counter()
    try:
        result = run_exploration(config, progress=True, observer=observe, interruptible=True)
    finally:
        if viewer is not None:
            viewer.close(states[0] if states else None)
    wall = time.perf_counter() - t0
    if states:
        recorder.finish(states[0], result.stopped_because)
        history.finish(states[0], result.stopped_because, result.trajectory_estimate)
    data = result.to_json()
    data["wall_time_s"] = round(wall, 3)
    write_result(out / "result.json", data)
    if result.trajectory_estimate is not None and result.trajectory_true is not None:
        from ugw_slam.evaluation.trajectory import write_tum

        dt = config.explorer.measure_step / config.robot.max_speed
        times = dt * np.arange(len(result.trajectory_true))
        write_tum(out / "trajectory.tum", times, result.trajectory_estimate)
        write_tum(out / "trajectory_true.tum", times, result.trajectory_true)
    elif states and history.failed is None:   # tracker poses: the history's believed ones
        from ugw_slam.evaluation.trajectory import write_tum

        write_tum(out / "trajectory.tum", *read_trajectory(out / HISTORY_FILE))
    snapshots = save_snapshots(recorder.frames, out)
    if not args.no_gif:
        write_gif(recorder.frames, out / "exploration.gif", progress=True)
    p = config.plate
    print(f"ugw explore: {result.strategy} on a {p.width:g}×{p.height:g} m plate "
          f"({result.grid} grid, {result.robot}, {result.backend} poses), seed {result.seed}")
    print(f"  coverage {data['coverage']:.1%} (error {result.error_coverage[-1]:.1%}), "
          f"distance {data['distance_m']:.2f} m, {result.steps} measurements, "
          f"{result.replans} replans")
    print(f"  smallest sensor-to-edge distance {result.min_edge_distance_m * 100:.1f} cm; "
          f"stopped: {result.stopped_because}; exploration {wall:.1f} s")
    if "ate_rmse_m" in data:
        corner = data["max_corner_error_m"]
        aligned = data["max_corner_error_aligned_m"]
        print(f"  SLAM ({result.backend}): ATE {data['ate_rmse_m'] * 100:.1f} cm, corner error "
              + ("n/a" if corner is None else f"{corner * 100:.1f} cm")
              + f" (world frame); after SE(2) alignment {data['ate_rmse_aligned_m'] * 100:.1f}"
              + " cm, " + ("n/a" if aligned is None else f"{aligned * 100:.1f} cm")
              + f"; {result.rebuilds} map rebuilds"
              + (f"; {result.tracker_fixes} tracker fixes" if result.tracker_fixes else "")
              + "; wrote trajectory.tum, trajectory_true.tum")
    prop = data.get("propagation") or {}
    online = prop.get("online", {})
    if prop.get("a0_group_velocity_m_s") is not None and online.get("skipped_because") is None:
        sigma = prop.get("a0_group_velocity_sigma_m_s")
        print(f"  propagation ({online.get('method', 'online estimate')}): A0 group "
              f"velocity {prop['a0_group_velocity_m_s']:.0f}"
              + ("" if sigma is None else f" ± {sigma:.0f}")
              + f" m/s (stated {prop['stated_a0_group_velocity_m_s']:.0f})")
    print(f"  wrote {out / 'result.json'}, {len(snapshots)} snapshots"
          + ("" if args.no_gif else ", exploration.gif"))
    code = exit_code(result.stopped_because)
    if code != EXIT_OK:
        print(f"ugw explore: {result.stopped_because} (exit code {code})", file=sys.stderr)
    return code
