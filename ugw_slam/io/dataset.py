"""Dataset format v1 (HDF5): a crash-safe recorder and a validating reader.

Layout (docs/dataset-format.md):

    /                      attrs format="ugw-dataset", version=1, sampling_rate, center_frequency,
                           cycles, plate_thickness, material, sensor_offset, description,
                           created (+ optional longitudinal_velocity, transverse_velocity)
    /excitation            float64 [n_exc]
    /measurements/time     float64 [N]            non-decreasing, seconds since start
    /measurements/signal   float32 [N, n_samples] one row per chunk, resizable
    /measurements/pose     float64 [N, 3]         NaN row where the tracker had no pose
    /measurements/odometry float64 [N, 3]         NaN row where there is no odometry
    /ground_truth          optional group, attr corners float64 [4, 2]

`DatasetWriter` is a crash-safe recorder (SWMR, flushed per measurement): a killed process
leaves every measurement appended before the last flush readable. `read_dataset` validates
everything and raises `DatasetError` naming the file and the field; an all-NaN pose or
odometry row means "unknown" and reads as ``None``.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import DatasetError, GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.io.measurement import Measurement

FORMAT_NAME = "ugw-dataset"
FORMAT_VERSION = 1
_ROWS = ("time", "signal", "pose", "odometry")


@dataclass(frozen=True)
class DatasetMeta:
    """Root attributes of a v1 file (SI units; `sensor_offset` in the robot frame)."""

    sampling_rate: float
    center_frequency: float
    cycles: int
    plate_thickness: float
    material: str
    sensor_offset: tuple[float, float]
    description: str = ""
    created: str = ""
    longitudinal_velocity: float | None = None
    transverse_velocity: float | None = None


@dataclass(frozen=True)
class Dataset:
    """A validated dataset held in memory; `dataset[i]` is the i-th `Measurement`."""

    path: Path
    meta: DatasetMeta
    excitation: NDArray[np.float64]
    time: NDArray[np.float64]
    signal: NDArray[np.float32]
    pose: NDArray[np.float64]
    odometry: NDArray[np.float64]
    ground_truth_corners: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.signal.shape[1])

    def __getitem__(self, i: int) -> Measurement:
        pose, odo = self.pose[i], self.odometry[i]
        return Measurement(time=float(self.time[i]), signal=self.signal[i],
                           pose=None if np.isnan(pose).all() else pose,
                           odometry=None if np.isnan(odo).all() else odo)

    def __iter__(self) -> Iterator[Measurement]:
        return (self[i] for i in range(len(self)))


# -- writing ---------------------------------------------------------------------------------

def _positive(name: str, value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise DatasetError(f"{where}: {name} must be a number, got {value!r}")
    if not (math.isfinite(float(value)) and float(value) > 0.0):
        raise DatasetError(f"{where}: {name} must be positive and finite, got {value!r}")
    return float(value)


def _check_meta(meta: DatasetMeta, where: str) -> None:
    for name in ("sampling_rate", "center_frequency", "plate_thickness"):
        _positive(name, getattr(meta, name), where)
    for name in ("longitudinal_velocity", "transverse_velocity"):
        if getattr(meta, name) is not None:
            _positive(name, getattr(meta, name), where)
    if isinstance(meta.cycles, bool) or not isinstance(meta.cycles, int | np.integer) \
            or meta.cycles < 1:
        raise DatasetError(f"{where}: cycles must be an integer >= 1, got {meta.cycles!r}")
    for name in ("material", "description", "created"):
        if not isinstance(getattr(meta, name), str):
            raise DatasetError(f"{where}: {name} must be a string, got {getattr(meta, name)!r}")
    if meta.created:
        try:
            _dt.datetime.fromisoformat(meta.created)
        except ValueError:
            raise DatasetError(f"{where}: created must be ISO 8601, got {meta.created!r}") from None
    off = _floats(meta.sensor_offset, "sensor_offset", where)
    if off.shape != (2,) or not np.all(np.isfinite(off)):
        raise DatasetError(f"{where}: sensor_offset must be two finite numbers, "
                           f"got {meta.sensor_offset!r}")


def _floats(value: Any, name: str, where: str) -> NDArray[np.float64]:
    """`value` as a float64 array; DatasetError naming `name` if it is not real numbers."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise DatasetError(f"{where}: {name} must be real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


def _pose_row(value: ArrayLike | None, name: str, where: str) -> NDArray[np.float64]:
    if value is None:
        return np.full(3, np.nan)
    row = _floats(value, f"measurement {name}", where)
    if row.shape != (3,) or not np.all(np.isfinite(row)):
        raise DatasetError(f"{where}: measurement {name} must be None or 3 finite numbers "
                           f"(x, y, yaw), got shape {row.shape}")
    return row


def _check_corners(corners: NDArray[np.float64], where: str) -> None:
    """Ground-truth corners must form a convex counter-clockwise plate (docs/dataset-format.md)."""
    try:
        Plate(corners)
    except GeometryError as exc:
        raise DatasetError(f"{where}: /ground_truth corners: {exc}") from None


class DatasetWriter:
    """Crash-safe recorder: `append` writes one measurement and flushes the file.

    Use as a context manager. `n_samples` fixes the record length; when None it is taken from
    the first appended signal. An existing file is refused unless `overwrite` is true.

    A process killed at any moment leaves every measurement appended before the last flush
    readable. The file uses the HDF5 1.10+ format in single-writer/multiple-reader (SWMR)
    mode, whose ordered metadata writes keep the file consistent on disk (see
    docs/decisions.md). An append writes the signal, pose and odometry rows, flushes, then
    writes the time row (fill value NaN) and flushes again, so a finite time row proves its
    measurement complete. A killed recorder leaves the "open for write" flag set;
    `read_dataset` then opens with ``swmr=True`` (after checking the file is not truncated);
    other tools need ``h5clear -s``. Every chunk of /excitation and /measurements/* gets a
    Fletcher-32 checksum (the 1.10 format checksums every metadata block), so a flipped byte
    anywhere but in the text of a string attribute is reported as corruption instead of read
    as data.
    """

    def __init__(self, path: str | Path, meta: DatasetMeta, excitation: ArrayLike, *,
                 n_samples: int | None = None, ground_truth_corners: ArrayLike | None = None,
                 overwrite: bool = False) -> None:
        self.path = Path(path)
        where = str(self.path)
        _check_meta(meta, where)
        exc = _floats(excitation, "excitation", where)
        if exc.ndim != 1 or exc.size == 0 or not np.all(np.isfinite(exc)):
            raise DatasetError(f"{where}: excitation must be a non-empty finite 1-D array, "
                               f"got shape {exc.shape}")
        corners = None
        if ground_truth_corners is not None:
            corners = _floats(ground_truth_corners, "ground_truth corners", where)
            if corners.shape != (4, 2) or not np.all(np.isfinite(corners)):
                raise DatasetError(f"{where}: ground_truth corners must be finite (4, 2), "
                                   f"got shape {corners.shape}")
            _check_corners(corners, where)
        if n_samples is not None and (isinstance(n_samples, bool)
                                      or not isinstance(n_samples, int | np.integer)
                                      or n_samples < 1):
            raise DatasetError(f"{where}: n_samples must be a positive integer, got {n_samples!r}")
        if self.path.exists() and not overwrite:
            raise DatasetError(f"{where}: dataset file exists; choose another file or pass "
                               "--overwrite (overwrite=True) to replace it")
        if not self.path.parent.is_dir():
            raise DatasetError(f"{where}: cannot create dataset file (no directory "
                               f"{self.path.parent})")
        try:  # the HDF5 1.10 format: needed for SWMR, readable by any HDF5 >= 1.10
            self._file = h5py.File(self.path, "w" if overwrite else "w-",
                                   libver=("v110", "v110"))
        except OSError as exc_:
            reason = exc_.strerror or str(exc_).split("(", 1)[0].strip()
            raise DatasetError(f"{where}: cannot create dataset file ({reason})") from None
        f = self._file
        created = meta.created or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["format"] = FORMAT_NAME
        f.attrs["version"] = np.int64(FORMAT_VERSION)
        f.attrs["sampling_rate"] = float(meta.sampling_rate)
        f.attrs["center_frequency"] = float(meta.center_frequency)
        f.attrs["cycles"] = np.int64(meta.cycles)
        f.attrs["plate_thickness"] = float(meta.plate_thickness)
        f.attrs["material"] = meta.material
        f.attrs["sensor_offset"] = np.asarray(meta.sensor_offset, dtype=np.float64)
        f.attrs["description"] = meta.description
        f.attrs["created"] = created
        for name in ("longitudinal_velocity", "transverse_velocity"):
            if getattr(meta, name) is not None:
                f.attrs[name] = float(getattr(meta, name))
        f.create_dataset("excitation", data=exc, chunks=exc.shape, fletcher32=True)
        if corners is not None:
            f.create_group("ground_truth").attrs["corners"] = corners
        g = f.create_group("measurements")
        g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,),
                         fillvalue=np.nan, fletcher32=True)
        for name in ("pose", "odometry"):
            g.create_dataset(name, shape=(0, 3), maxshape=(None, 3), dtype=np.float64,
                             chunks=(256, 3), fletcher32=True)
        self._n_samples = n_samples
        self._count = 0
        self._last_time = -math.inf
        if n_samples is not None:
            self._create_signal(n_samples)
        f.flush()

    def _create_signal(self, n_samples: int) -> None:
        """Create the signal dataset, the last object of the file, then enter SWMR mode."""
        self._file["measurements"].create_dataset(
            "signal", shape=(0, n_samples), maxshape=(None, n_samples), dtype=np.float32,
            chunks=(1, n_samples), fletcher32=True)
        self._n_samples = n_samples
        self._file.swmr_mode = True
        g = self._file["measurements"]
        self._rows: dict[str, h5py.Dataset] = {name: g[name] for name in _ROWS}

    def __len__(self) -> int:
        return self._count

    def append(self, m: Measurement) -> None:
        """Write one measurement (time non-decreasing, finite 1-D signal) and flush."""
        where = str(self.path)
        if not self._file:
            raise DatasetError(f"{where}: writer is closed")
        if isinstance(m.time, bool) or not isinstance(m.time, int | float | np.number) \
                or isinstance(m.time, complex | np.complexfloating):
            raise DatasetError(f"{where}: measurement time must be a number, got {m.time!r}")
        t = float(m.time)
        if not math.isfinite(t) or t < self._last_time:
            raise DatasetError(f"{where}: measurement time must be finite and non-decreasing, "
                               f"got {t!r} after {self._last_time!r}")
        z = _floats(m.signal, "measurement signal", where)
        if z.ndim != 1 or z.size == 0 or not np.all(np.isfinite(z)):
            raise DatasetError(f"{where}: measurement signal must be a finite 1-D array, "
                               f"got shape {z.shape}")
        if self._n_samples is None:
            self._create_signal(z.size)
        if z.size != self._n_samples:
            raise DatasetError(f"{where}: measurement signal has {z.size} samples, "
                               f"the file has {self._n_samples}")
        pose = _pose_row(m.pose, "pose", where)
        odo = _pose_row(m.odometry, "odometry", where)
        d = self._rows
        i = self._count
        for name, row in (("signal", z.astype(np.float32)), ("pose", pose), ("odometry", odo)):
            d[name].resize(i + 1, axis=0)
            d[name][i] = row
        self._file.flush()
        d["time"].resize(i + 1, axis=0)  # the time row marks the measurement complete
        d["time"][i] = t
        self._file.flush()
        self._count = i + 1
        self._last_time = t

    def close(self) -> None:
        if self._file:
            if self._n_samples is None:  # nothing appended and no record length given
                self._create_signal(1)
            self._file.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading ---------------------------------------------------------------------------------

def _attr(f: h5py.File, name: str, where: str, required: bool = True) -> Any:
    if name not in f.attrs:
        if required:
            raise DatasetError(f"{where}: missing root attribute {name!r}")
        return None
    value = f.attrs[name]
    return value.decode() if isinstance(value, bytes) else value


def _string(f: h5py.File, name: str, where: str) -> str:
    value = _attr(f, name, where)
    if not isinstance(value, str):
        raise DatasetError(f"{where}: attribute {name!r} must be a string, got {value!r}")
    return value


def _array(group: h5py.Group, name: str, where: str, dtype: type, ndim: int,
           width: int | None = None) -> NDArray[Any]:
    if name not in group:
        raise DatasetError(f"{where}: missing dataset {group.name.rstrip('/')}/{name}")
    d = group[name]
    field = f"{group.name.rstrip('/')}/{name}"
    if not isinstance(d, h5py.Dataset):
        raise DatasetError(f"{where}: {field} must be a dataset")
    if d.dtype.kind != np.dtype(dtype).kind or d.dtype.itemsize != np.dtype(dtype).itemsize:
        raise DatasetError(f"{where}: {field} must be {np.dtype(dtype)}, got {d.dtype}")
    if d.ndim != ndim or (width is not None and d.shape[1] != width):
        expect = "[N]" if ndim == 1 else f"[N, {width if width is not None else 'n'}]"
        raise DatasetError(f"{where}: {field} must have shape {expect}, got {d.shape}")
    # Uncompressed data cannot take more bytes than the file, bar the row in flight.
    row = d.dtype.itemsize * int(np.prod(d.shape[1:], dtype=np.int64))
    declared = row * d.shape[0]
    size = Path(where).stat().st_size
    if _uncompressed(d) and declared - row > size:
        raise DatasetError(f"{where}: {field} declares shape {d.shape} ({declared} bytes) but "
                           f"the file has {size} bytes (corrupted)")
    return d[()].astype(dtype, copy=False)  # native byte order


_CHECKSUM_FILTERS = (h5py.h5z.FILTER_FLETCHER32, h5py.h5z.FILTER_SHUFFLE)


def _uncompressed(d: h5py.Dataset) -> bool:
    """True if the dataset's filters (if any) only checksum or shuffle, never compress."""
    plist = d.id.get_create_plist()
    return all(plist.get_filter(k)[0] in _CHECKSUM_FILTERS for k in range(plist.get_nfilters()))


def _read_meta(f: h5py.File, where: str) -> DatasetMeta:
    fmt = _attr(f, "format", where)
    if not isinstance(fmt, str) or fmt != FORMAT_NAME:
        raise DatasetError(f"{where}: attribute 'format' must be {FORMAT_NAME!r}, got {fmt!r}")
    version = _attr(f, "version", where)
    if not isinstance(version, int | np.integer) or isinstance(version, bool | np.bool_) \
            or int(version) != FORMAT_VERSION:
        raise DatasetError(f"{where}: attribute 'version' must be {FORMAT_VERSION} "
                           f"(this reader knows only v1), got {version!r}")
    offset = np.asarray(_attr(f, "sensor_offset", where))
    if offset.shape != (2,) or not np.issubdtype(offset.dtype, np.number):
        raise DatasetError(f"{where}: attribute 'sensor_offset' must be 2 numbers, "
                           f"got {offset!r}")
    cycles = _attr(f, "cycles", where)
    if not isinstance(cycles, int | np.integer) or isinstance(cycles, bool | np.bool_):
        raise DatasetError(f"{where}: attribute 'cycles' must be an integer, got {cycles!r}")
    created = _string(f, "created", where)
    try:
        _dt.datetime.fromisoformat(created)
    except ValueError:
        raise DatasetError(f"{where}: attribute 'created' must be ISO 8601, "
                           f"got {created!r}") from None
    meta = DatasetMeta(
        sampling_rate=_positive("attribute 'sampling_rate'", _attr(f, "sampling_rate", where),
                                where),
        center_frequency=_positive("attribute 'center_frequency'",
                                   _attr(f, "center_frequency", where), where),
        cycles=int(cycles),
        plate_thickness=_positive("attribute 'plate_thickness'",
                                  _attr(f, "plate_thickness", where), where),
        material=_string(f, "material", where),
        sensor_offset=(float(offset[0]), float(offset[1])),
        description=_string(f, "description", where),
        created=created,
        longitudinal_velocity=_optional_velocity(f, "longitudinal_velocity", where),
        transverse_velocity=_optional_velocity(f, "transverse_velocity", where))
    _check_meta(meta, where)
    return meta


def _optional_velocity(f: h5py.File, name: str, where: str) -> float | None:
    value = _attr(f, name, where, required=False)
    return None if value is None else _positive(f"attribute {name!r}", value, where)


def _check_pose_rows(a: NDArray[np.float64], field: str, where: str) -> None:
    nan = np.isnan(a)
    partial = nan.any(axis=1) & ~nan.all(axis=1)
    if partial.any() or np.isinf(a).any():
        i = int(np.flatnonzero(partial | np.isinf(a).any(axis=1))[0])
        raise DatasetError(f"{where}: {field} row {i} must be all finite or all NaN, "
                           f"got {a[i].tolist()}")


def _read(f: h5py.File, where: str) -> Dataset:
    meta = _read_meta(f, where)
    exc = _array(f, "excitation", where, np.float64, 1)
    if exc.size == 0 or not np.all(np.isfinite(exc)):
        raise DatasetError(f"{where}: /excitation must be non-empty and finite")
    if "measurements" not in f or not isinstance(f["measurements"], h5py.Group):
        raise DatasetError(f"{where}: missing group /measurements")
    g = f["measurements"]
    time = _array(g, "time", where, np.float64, 1)
    signal = _array(g, "signal", where, np.float32, 2)
    pose = _array(g, "pose", where, np.float64, 2, 3)
    odometry = _array(g, "odometry", where, np.float64, 2, 3)
    n = time.shape[0]
    if n and np.isnan(time[-1]):  # in flight: time row allocated (fill NaN), never written
        n -= 1
        time = time[:n]
    arrays = {"signal": signal, "pose": pose, "odometry": odometry}
    for name, arr in arrays.items():
        if arr.shape[0] not in (n, n + 1):  # n + 1: a row without its time (in flight)
            raise DatasetError(f"{where}: /measurements/{name} has {arr.shape[0]} rows but "
                               f"/measurements/time has {n}")
        arrays[name] = arr[:n]
    signal, pose, odometry = arrays["signal"], arrays["pose"], arrays["odometry"]
    if n and signal.shape[1] < 1:
        raise DatasetError(f"{where}: /measurements/signal has no samples per row")
    if not np.all(np.isfinite(time)):
        raise DatasetError(f"{where}: /measurements/time contains NaN or inf")
    if n > 1 and np.any(np.diff(time) < 0):
        i = int(np.flatnonzero(np.diff(time) < 0)[0])
        raise DatasetError(f"{where}: /measurements/time must be non-decreasing "
                           f"(row {i + 1}: {time[i + 1]!r} < {time[i]!r})")
    if not np.all(np.isfinite(signal)):
        i = int(np.flatnonzero(~np.isfinite(signal).all(axis=1))[0])
        raise DatasetError(f"{where}: /measurements/signal row {i} contains NaN or inf")
    _check_pose_rows(pose, "/measurements/pose", where)
    _check_pose_rows(odometry, "/measurements/odometry", where)
    corners = None
    if "ground_truth" in f:
        gt = f["ground_truth"]
        if "corners" not in gt.attrs:
            raise DatasetError(f"{where}: /ground_truth is missing attribute 'corners'")
        corners = np.asarray(gt.attrs["corners"])
        if corners.shape != (4, 2) or not np.issubdtype(corners.dtype, np.floating) \
                or not np.all(np.isfinite(corners)):
            raise DatasetError(f"{where}: /ground_truth corners must be finite float (4, 2), "
                               f"got shape {corners.shape} {corners.dtype}")
        corners = corners.astype(np.float64)
        _check_corners(corners, where)
    return Dataset(path=Path(where), meta=meta, excitation=exc, time=time, signal=signal,
                   pose=pose, odometry=odometry, ground_truth_corners=corners)


_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _open(path: Path) -> h5py.File:
    """Open read-only; a file left "open for write" by a killed SWMR recorder is opened with
    swmr=True, after checking the superblock's end-of-file address against the file size
    (an SWMR reader would retry a truncated file's metadata for a long time)."""
    with path.open("rb") as fh:
        head = fh.read(36)
    if len(head) == 36 and head[:8] == _SIGNATURE and head[8] in (2, 3) and head[9] == 8:
        eof = int.from_bytes(head[28:36], "little")
        if path.stat().st_size < eof:
            raise DatasetError(f"{path}: not a readable ugw-dataset HDF5 file (truncated: "
                               f"{path.stat().st_size} of {eof} bytes)")
        if head[11]:  # file consistency flags: a writer has it open or was killed
            return h5py.File(path, "r", swmr=True)
    return h5py.File(path, "r")


def read_dataset(path: str | Path) -> Dataset:
    """Read and validate a format-v1 file; any violation raises DatasetError(file, field).

    The reader drops a trailing NaN time row and any signal/pose/odometry row beyond the
    last time row: the measurement in flight, no more. It refuses: a missing, empty,
    foreign, truncated or corrupted file (checksums; files written without them still
    read); a directory; a wrong format name or version; missing or mistyped attributes;
    datasets of the wrong dtype, shape or row count, or declaring more data than the file
    holds; non-finite or decreasing time; non-finite signal rows; pose/odometry rows partly
    NaN; ground-truth corners that are not a convex counter-clockwise quadrilateral.
    """
    path = Path(path)
    where = str(path)
    if not path.exists():
        raise DatasetError(f"{where}: no such dataset file")
    if not path.is_file():  # a directory, or a FIFO that would block the read
        kind = "a directory" if path.is_dir() else "not a regular file"
        raise DatasetError(f"{where}: {kind}, not a dataset file")
    try:
        with _open(path) as f:
            return _read(f, where)
    except DatasetError:
        raise
    except PermissionError as exc:
        raise DatasetError(f"{where}: cannot open dataset file ({exc.strerror})") from None
    except MemoryError:
        raise DatasetError(f"{where}: too large to load into memory") from None
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise DatasetError(f"{where}: not a readable ugw-dataset HDF5 file (corrupted, "
                           f"truncated or still open by a writer: {' '.join(str(exc).split())})") \
            from None
