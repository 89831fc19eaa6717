"""Run history: the loop observer that writes history.h5 as a run goes, and its reader.

`HistoryWriter` is called after every measurement (a `LoopState` observer): it takes the
measurement (time, believed pose, true sensor position when the world knows it, raw record,
echoes) and, when the plan count changed, the grid with the planner's frontiers, goal and
plate estimate, and appends them to resizable HDF5 datasets in blocks of a few measurements,
each flushed (SWMR, as the dataset recorder: a killed run keeps what was flushed; memory
holds one block). `finish` adds the grid at the end and the final trajectory.
`open_history` reads a file back as the bag export's `BagRun`. Every dataset, unit and
frame: docs/result-format.md, "history.h5".
"""

from __future__ import annotations

import datetime as _dt
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from explorer.engine.explorer import LoopState
from ugw_slam.core.config import Config
from ugw_slam.core.errors import DatasetError
from ugw_slam.core.geometry import robot_position
from ugw_slam.io.ros_export import BagRun, GridFrame, echo_row, occupancy_values
from ugw_slam.sensing.pipeline import ECHOES_KEPT

FloatArray = NDArray[np.float64]

HISTORY_FILE = "history.h5"
FORMAT_NAME = "ugw-history"
FORMAT_VERSION = 1
#: how a grid value p (0 in-plate, 0.5 unknown, 1 outside) is stored (`occupancy_values`)
CELL_RULE = "round(100 p) in 0..100; -1 where p == 0.5 exactly (the prior: never updated)"

#: measurement rows: name → (trailing shape, dtype)
_ROWS: dict[str, tuple[tuple[int, ...], Any]] = {
    "time": ((), np.float64), "distance": ((), np.float64), "sensor_xy": ((2,), np.float64),
    "heading": ((), np.float64), "pose": ((3,), np.float64),
    "echoes": ((ECHOES_KEPT,), np.float64)}
#: grid rows (one per replan, and one at the end)
_GRID_ROWS: dict[str, tuple[tuple[int, ...], Any]] = {
    "step": ((), np.int64), "time": ((), np.float64), "replans": ((), np.int64),
    "origin": ((2,), np.float64), "cell": ((), np.float64), "shape": ((2,), np.int64),
    "cells_start": ((), np.int64), "goal": ((2,), np.float64),
    "plate_estimate": ((4, 2), np.float64), "frontiers_start": ((), np.int64),
    "frontiers_count": ((), np.int64)}


def _fitted(record: FloatArray | None, n: int) -> NDArray[np.float32]:
    """The record as n float32 samples: cut or NaN-padded (NaN throughout for none)."""
    out = np.full(n, np.nan, np.float32)
    if record is not None:
        r = np.asarray(record, dtype=np.float32).ravel()[:n]
        out[:r.size] = r
    return out


class HistoryWriter:
    """Observer writing `path` (created at the first measurement; docs/result-format.md).

    `sensor_offset` is the sensor in the robot frame [m] (the believed robot pose is the
    believed sensor position moved back by it); the time of measurement k (0-based) is
    k · explorer.measure_step / robot.max_speed, the clock of trajectory.tum. Measurements
    are written and flushed in blocks of BLOCK, with the grid rows taken meanwhile (a grid's
    cells and frontiers at once), and at the end."""

    #: measurements held in memory before they are written and flushed
    BLOCK = 20

    def __init__(self, path: str | Path, config: Config, sensor_offset: ArrayLike,
                 command: str) -> None:
        self.path = Path(path)
        self.dt = config.explorer.measure_step / config.robot.max_speed
        self.sampling_rate = float(config.signal.sampling_rate)
        self.offset = np.asarray(sensor_offset, dtype=float).reshape(2)
        self.command, self.grid = command, config.explorer.grid
        self._file: h5py.File | None = None
        self._ds: dict[str, h5py.Dataset] = {}          # "group/name" → dataset
        self._rows: dict[str, list[Any]] = {}           # rows held, by the same keys
        self._size: dict[str, int] = {}                 # rows written, by the same keys
        self._samples = 1                               # record length
        self._count = 0          # measurements seen
        self._replans = 0
        self._grid_step = -1
        #: why the history stopped being written (None while it is written)
        self.failed: str | None = None

    # -- writing ------------------------------------------------------------------------
    def _open(self, state: LoopState) -> h5py.File:
        n_samples = 1 if state.record is None else max(1, int(np.size(state.record)))
        f = h5py.File(self.path, "w", libver=("v110", "v110"))
        f.attrs.update({
            "format": FORMAT_NAME, "version": np.int64(FORMAT_VERSION), "command": self.command,
            "frame": "world", "time_step_s": self.dt, "sampling_rate": self.sampling_rate,
            "sensor_offset": self.offset, "grid": self.grid, "cell_rule": CELL_RULE,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "complete": False, "stopped_because": ""})
        if state.plate_true is not None:
            f.attrs["plate_true"] = np.asarray(state.plate_true.corners, dtype=float)
        m = f.create_group("measurements")
        rows = dict(_ROWS)
        if state.plate_true is not None:   # the world knows the truth
            rows["true_sensor_xy"] = ((2,), np.float64)
        for name, (shape, dtype) in rows.items():
            m.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                             chunks=(256, *shape))
        m.create_dataset("record", shape=(0, n_samples), maxshape=(None, n_samples),
                         dtype=np.float32, chunks=(1, n_samples), shuffle=True,
                         compression="gzip", compression_opts=1)
        g = f.create_group("grids")
        for name, (shape, dtype) in _GRID_ROWS.items():
            g.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                             chunks=(64, *shape))
        g.create_dataset("cells", shape=(0,), maxshape=(None,), dtype=np.int8,
                         chunks=(1 << 16,), compression="gzip", compression_opts=4)
        g.create_dataset("frontier_xy", shape=(0, 2), maxshape=(None, 2), dtype=np.float64,
                         chunks=(1024, 2), compression="gzip")
        g.create_dataset("frontier_valid", shape=(0,), maxshape=(None,), dtype=np.bool_,
                         chunks=(1024,))
        f.swmr_mode = True
        self._ds = {f"{group}/{name}": f[group][name] for group in ("measurements", "grids")
                    for name in f[group]}
        self._size = dict.fromkeys(self._ds, 0)
        self._samples = n_samples
        held = {f"measurements/{name}" for name in m} | {f"grids/{name}" for name in _GRID_ROWS}
        self._rows = {key: [] for key in self._ds if key in held}
        return f

    def __call__(self, state: LoopState) -> None:
        """Take the measurement just made and, after a replan, the grid. A write that
        fails (a full disk, a removed folder) warns once and ends the history; the run
        goes on (`failed`)."""
        if self.failed is None:
            try:
                self._take(state)
            except (OSError, ValueError, RuntimeError) as exc:
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        self.failed = f"{self.path}: {' '.join(str(exc).split())}"
        print(f"ugw: history: {self.failed}; the run goes on without it", file=sys.stderr)
        if self._file is not None:
            try:
                self._file.close()
            except (OSError, ValueError, RuntimeError):
                pass
            self._file = None

    def _take(self, state: LoopState) -> None:
        if self._file is None:
            self._file = self._open(state)
        k = self._count
        self._count += 1
        xy = np.asarray(state.believed[-1], dtype=float)
        body = robot_position(xy, state.heading, self.offset)
        row: dict[str, ArrayLike] = {
            "time": k * self.dt, "distance": state.distance, "sensor_xy": xy,
            "heading": state.heading, "pose": [body[0], body[1], state.heading],
            "echoes": echo_row(state.observation, ECHOES_KEPT),
            "record": _fitted(state.record, self._samples)}
        if "measurements/true_sensor_xy" in self._rows:
            row["true_sensor_xy"] = state.trajectory[-1]
        self._hold("measurements", row)
        if state.replans != self._replans:
            self._replans = state.replans
            self._grid(state)
        if len(self._rows["measurements/time"]) >= self.BLOCK:
            self._write_rows()

    def _hold(self, group: str, row: dict[str, ArrayLike]) -> None:
        for name, value in row.items():
            self._rows[f"{group}/{name}"].append(value)

    def _append(self, key: str, values: ArrayLike) -> int:
        """Append rows to the dataset `key` (resizable along axis 0); returns the first new
        row. The sizes are kept here: asking HDF5 for a shape in SWMR mode is slow."""
        ds = self._ds[key]
        v = np.atleast_1d(np.asarray(values, dtype=ds.dtype))
        n = self._size[key]
        ds.resize(n + len(v), axis=0)
        ds[n:] = v
        self._size[key] = n + len(v)
        return n

    def _write_rows(self) -> None:
        """Write the measurement and grid rows held, then flush the file."""
        for key, values in self._rows.items():
            if values:
                self._append(key, values)
                values.clear()
        self._file.flush()  # type: ignore[union-attr]

    def _grid(self, state: LoopState) -> None:
        """Write the grid's cells and frontiers; hold its row for the next block."""
        spec = state.mapper.spec
        cells = occupancy_values(state.mapper.probability)
        fr = state.frontiers
        xy = np.zeros((0, 2)) if fr is None else np.asarray(fr.xy, dtype=float)
        row: dict[str, ArrayLike] = {
            "step": state.step, "time": (self._count - 1) * self.dt, "replans": state.replans,
            "origin": spec.origin, "cell": spec.cell, "shape": spec.shape,
            "cells_start": self._append("grids/cells", cells.ravel()),
            "goal": np.full(2, np.nan) if state.goal is None else state.goal,
            "plate_estimate": (np.full((4, 2), np.nan) if state.plate_estimate is None
                               else state.plate_estimate.corners),
            "frontiers_start": self._append("grids/frontier_xy", xy),
            "frontiers_count": len(xy)}
        self._append("grids/frontier_valid", np.zeros(0, bool) if fr is None else fr.valid)
        self._hold("grids", row)
        self._grid_step = state.step

    def finish(self, state: LoopState, stopped_because: str,
               trajectory: ArrayLike | None = None) -> None:
        """End the file: the grid at the end (unless the last row holds it), then, outside
        SWMR, the final trajectory (`trajectory` (N, 3) robot poses, e.g. a backend's
        smoothed ones; None: the believed poses) and the attributes `complete` and
        `stopped_because`. Nothing happens when no measurement was taken or the history
        failed."""
        f = self._file
        if f is None or self.failed is not None:
            return
        try:
            self._finish(f, state, stopped_because, trajectory)
        except (OSError, ValueError, RuntimeError) as exc:
            self._fail(exc)

    def _finish(self, f: h5py.File, state: LoopState, stopped_because: str,
                trajectory: ArrayLike | None) -> None:
        if self._grid_step != state.step:
            self._grid(state)
        self._write_rows()
        f.close()
        self._file = None
        with h5py.File(self.path, "r+") as f:
            poses = (f["measurements/pose"][()] if trajectory is None
                     else np.asarray(trajectory, dtype=float).reshape(-1, 3))
            final = f.create_group("final")
            final.create_dataset("time", data=self.dt * np.arange(len(poses)))
            final.create_dataset("pose", data=poses)
            f.attrs["complete"], f.attrs["stopped_because"] = True, stopped_because


# -- reading ----------------------------------------------------------------------------
def read_trajectory(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """(times (N,) s, robot poses (N, 3)) of a finished history: its final trajectory."""
    with h5py.File(path, "r") as f:
        return f["final/time"][()], f["final/pose"][()]


def _grid_frames(f: h5py.File) -> Iterator[GridFrame]:
    g = f["grids"]
    rows = {name: g[name][()] for name in _GRID_ROWS}
    for i in range(len(rows["step"])):
        shape = tuple(int(v) for v in rows["shape"][i])
        start = int(rows["cells_start"][i])
        cells = g["cells"][start:start + shape[0] * shape[1]].reshape(shape)
        f0, nf = int(rows["frontiers_start"][i]), int(rows["frontiers_count"][i])
        goal, corners = rows["goal"][i], rows["plate_estimate"][i]
        yield GridFrame(
            stamp=float(rows["time"][i]), origin=(float(rows["origin"][i, 0]),
                                                  float(rows["origin"][i, 1])),
            cell=float(rows["cell"][i]), values=cells,
            frontiers=g["frontier_xy"][f0:f0 + nf], frontier_valid=g["frontier_valid"][f0:f0 + nf],
            goal=None if np.isnan(goal).any() else goal,
            plate_estimate=None if np.isnan(corners).any() else corners)


def _read(path: Path) -> h5py.File:
    """An HDF5 file, read-only; one left open for write by a killed run with SWMR."""
    try:
        return h5py.File(path, "r")
    except OSError:
        try:
            return h5py.File(path, "r", swmr=True)
        except OSError as exc:
            raise DatasetError(f"{path}: not a readable HDF5 file ({exc})") from None


def is_history(path: str | Path) -> bool:
    """Whether `path` is an HDF5 file with the history's format attribute."""
    if not h5py.is_hdf5(path):
        return False
    with _read(Path(path)) as f:
        return bool(f.attrs.get("format") == FORMAT_NAME)


def _open_file(path: Path) -> h5py.File:
    """The history file, read-only; DatasetError naming it when it is not one."""
    f = _read(path)
    if f.attrs.get("format") != FORMAT_NAME or "measurements" not in f:
        f.close()
        raise DatasetError(f"{path}: not a ugw run history (no format attribute "
                           f"{FORMAT_NAME!r})")
    return f


@contextmanager
def open_history(path: str | Path) -> Iterator[BagRun]:
    """The history at `path` as the bag export's `BagRun` (records read row by row while
    the context is open); DatasetError naming the file for anything else."""
    path = Path(path)
    with _open_file(path) as f:
        m = f["measurements"]
        final = f.get("final")
        true_plate = f.attrs.get("plate_true")
        yield BagRun(
            time=m["time"][()], pose=m["pose"][()],
            sensor_offset=np.asarray(f.attrs["sensor_offset"], dtype=float),
            records=m["record"], sampling_rate=float(f.attrs["sampling_rate"]),
            echoes=m["echoes"][()], grids=_grid_frames(f),
            true_sensor_xy=m["true_sensor_xy"][()] if "true_sensor_xy" in m else None,
            plate_true=None if true_plate is None else np.asarray(true_plate, dtype=float),
            final_time=None if final is None else final["time"][()],
            final_pose=None if final is None else final["pose"][()])
