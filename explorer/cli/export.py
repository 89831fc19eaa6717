"""`ugw export RUN_DIR|DATASET.h5 --to bag`: a run or a dataset as a ROS 2 bag (docs/ros.md).

A run folder of `ugw explore`, `ugw live` or `ugw record` (or its history.h5 itself) is
exported from its history (docs/result-format.md, "history.h5"): every measurement, the grid
after every replan and at the end. A format-v1 dataset is processed first as by `ugw process`
(the configuration's backend.kind and explorer.grid), and its poses, records, echoes (after
the echo gate), plate estimate and final grid (once, at the last measurement: the offline
path keeps no grids along the way) are exported. Writes OUT/bag (rosbag2, MCAP storage with
zstd chunks), result.json and config.toml.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ugw_slam.core.config import Config

NAME = "export"
HELP = "write a run folder (its history.h5) or a recorded dataset as a ROS 2 bag (MCAP)"
FORMATS = ("bag",)
#: the bag folder inside --out
BAG_DIR = "bag"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, metavar="RUN_DIR|DATASET.h5",
                        help="a run folder of ugw explore/live/record (with history.h5), a "
                             "history.h5, or a format-v1 dataset")
    parser.add_argument("--to", required=True, choices=FORMATS,
                        help="output format: bag (ROS 2 rosbag2 folder, MCAP storage)")


def source_kind(source: Path) -> tuple[str, Path]:
    """("history", path of history.h5) or ("dataset", path); DatasetError naming the file
    for a missing path or a folder without history.h5 (a file that is neither is refused
    by the dataset reader)."""
    from explorer.experiments.history import HISTORY_FILE, is_history
    from ugw_slam.core.errors import DatasetError

    if not source.exists():
        raise DatasetError(f"{source}: no such file or directory")
    if source.is_dir():
        history = source / HISTORY_FILE
        if not history.is_file():
            raise DatasetError(f"{source}: no {HISTORY_FILE} in this folder (not a run folder "
                               "of ugw explore, live or record)")
        return "history", history
    return ("history" if is_history(source) else "dataset"), source


def dataset_run(path: Path, config: Config) -> tuple[Any, Any]:
    """The processed dataset (`ProcessResult`) and its `BagRun`: the poses and times of
    trajectory.tum, the records at the processed rows, the echoes after the gate, the final
    grid with the plate estimate, the file's ground truth."""
    import numpy as np

    from ugw_slam.io.dataset import read_dataset
    from ugw_slam.io.ros_export import BagRun, GridFrame, echo_row, occupancy_values
    from ugw_slam.offline import process_dataset
    from ugw_slam.sensing.pipeline import ECHOES_KEPT

    ds = read_dataset(path)
    result = process_dataset(ds, config, backend=config.backend.kind, grid=config.explorer.grid)
    echoes = np.array([echo_row(obs, ECHOES_KEPT) for obs in result.observations]
                      ).reshape(result.n_processed, ECHOES_KEPT)
    spec, est = result.mapper.spec, result.plate_estimate
    grid = GridFrame(stamp=float(result.times[-1]), origin=spec.origin, cell=spec.cell,
                     values=occupancy_values(result.mapper.probability),
                     plate_estimate=None if est is None else est.corners)
    true = result.plate_true
    run = BagRun(time=result.times, pose=result.trajectory,
                 sensor_offset=np.asarray(ds.meta.sensor_offset, dtype=float),
                 records=ds.signal[result.rows], sampling_rate=ds.meta.sampling_rate,
                 echoes=echoes, grids=[grid], plate_true=None if true is None else true.corners,
                 final_time=result.times, final_pose=result.trajectory)
    return result, run


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    from explorer.cli.common import write_result
    from explorer.experiments.history import open_history
    from ugw_slam.io.ros_export import BAG_VERSION, STORE, write_bag

    kind, path = source_kind(args.source)
    bag = out / BAG_DIR
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    if kind == "history":
        with open_history(path) as data:
            topics = write_bag(data, bag)
            n = len(data.time)
    else:
        result, data = dataset_run(path, config)
        result.config.write(out / "config.toml")   # with the dataset's attributes
        topics = write_bag(data, bag)
        n = len(data.time)
        extra = {"backend": result.backend, "grid": result.grid}
    wall = time.perf_counter() - t0
    files = sorted(str(p.relative_to(out)) for p in bag.iterdir())
    size = sum(p.stat().st_size for p in bag.iterdir())
    write_result(out / "result.json", {
        "source": str(args.source), "source_kind": kind, "format": args.to, **extra,
        "bag": BAG_DIR, "storage": "mcap", "compression": "zstd",
        "rosbag2_version": BAG_VERSION, "typestore": STORE, "n_measurements": n,
        "n_grids": topics["/map"].count if "/map" in topics else 0,
        "topics": {t: {"type": s.msgtype, "count": s.count, "frame_id": s.frame_id}
                   for t, s in topics.items()},
        "bag_size_bytes": size, "wall_time_s": round(wall, 3), "files": files})
    print(f"ugw export: {n} measurements of {args.source} ({kind}) as a ROS 2 bag: "
          f"{len(topics)} topics, {sum(s.count for s in topics.values())} messages, "
          f"{size / 1e6:.1f} MB in {wall:.1f} s; wrote {bag}, {out / 'result.json'}")
    return 0
