"""A corpus of broken files, built at test time (nothing binary is committed).

`write_valid` writes a small good format-v1 dataset with the project's writer; every entry
of `DATASETS` turns such a file (or nothing) into one broken file and names the text its
`DatasetError` must contain. `CONFIGS` does the same for TOML configuration files.
`truncated` and `flipped` are the building blocks of the random corruption tests.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ugw_slam.io.dataset import DatasetMeta, DatasetWriter
from ugw_slam.io.measurement import Measurement

META = DatasetMeta(sampling_rate=1.25e6, center_frequency=100e3, cycles=2,
                   plate_thickness=0.006, material="steel", sensor_offset=(0.32, 0.0),
                   description="corpus")
N_ROWS = 6
N_SAMPLES = 64
CORNERS = np.array([[0.0, 0.0], [1.7, 0.0], [1.7, 1.0], [0.0, 1.0]])


def write_valid(path: Path, n: int = N_ROWS, seed: int = 0) -> Path:
    """A good dataset: n rows, row 2 without a tracker pose (NaN row), ground truth."""
    rng = np.random.default_rng(seed)
    with DatasetWriter(path, META, np.hanning(9), ground_truth_corners=CORNERS) as w:
        for i in range(n):
            w.append(Measurement(0.5 * i, rng.normal(size=N_SAMPLES),
                                 pose=None if i == 2 else rng.normal(size=3),
                                 odometry=rng.normal(size=3)))
    return path


def truncated(data: bytes, keep: int) -> bytes:
    """The first `keep` bytes of a file (a copy cut short or a disk that filled up)."""
    return data[:keep]


def flipped(data: bytes, offsets: list[int], bits: list[int]) -> bytes:
    """`data` with bit `bits[k]` of byte `offsets[k]` inverted (bit rot, a bad copy)."""
    out = bytearray(data)
    for off, bit in zip(offsets, bits, strict=True):
        out[off % len(out)] ^= 1 << (bit % 8)
    return bytes(out)


@dataclass(frozen=True)
class Broken:
    """One broken file: `build(directory)` writes it and returns its path."""

    name: str
    build: Callable[[Path], Path]
    message: str


def _mutated(fn: Callable[[h5py.File], None]) -> Callable[[Path], Path]:
    def build(directory: Path) -> Path:
        path = write_valid(directory / "broken.h5")
        with h5py.File(path, "a") as f:
            fn(f)
        return path
    return build


def _raw(data: bytes | Callable[[bytes], bytes]) -> Callable[[Path], Path]:
    def build(directory: Path) -> Path:
        path = directory / "broken.h5"
        if callable(data):
            good = write_valid(directory / "good.h5").read_bytes()
            path.write_bytes(data(good))
        else:
            path.write_bytes(data)
        return path
    return build


def _attr(name: str, value: object) -> Callable[[h5py.File], None]:
    return lambda f: f.attrs.__setitem__(name, value)


def _drop_attr(name: str) -> Callable[[h5py.File], None]:
    return lambda f: f.attrs.__delitem__(name)


def _replace(name: str, data: object, **kw: object) -> Callable[[h5py.File], None]:
    def fn(f: h5py.File) -> None:
        del f[name]
        f.create_dataset(name, data=data, **kw)
    return fn


def _row(name: str, i: int, value: object) -> Callable[[h5py.File], None]:
    def fn(f: h5py.File) -> None:
        f[name][i] = value
    return fn


def _huge_signal(f: h5py.File) -> None:
    """A signal that declares 10⁹ rows of 64 samples (256 GB) in a file of a few kB."""
    del f["measurements/signal"]
    d = f["measurements"].create_dataset("signal", shape=(N_ROWS, N_SAMPLES),
                                         maxshape=(None, N_SAMPLES), dtype=np.float32,
                                         chunks=(1, N_SAMPLES))
    d.resize(10**9, axis=0)
    for name in ("time", "pose", "odometry"):
        f["measurements"][name].resize(10**9, axis=0)


def _bare_hdf5(path: Path) -> Path:
    with h5py.File(path, "w") as f:
        f.create_dataset("data", data=np.arange(3.0))
    return path


def _directory(directory: Path) -> Path:
    path = directory / "adir.h5"
    path.mkdir()
    return path


def _missing(directory: Path) -> Path:
    return directory / "missing.h5"


def _file_as_group(name: str) -> Callable[[h5py.File], None]:
    def fn(f: h5py.File) -> None:
        del f[name]
        f.create_group(name)
    return fn


DATASETS: list[Broken] = [
    # not a dataset at all
    Broken("missing file", _missing, "no such dataset file"),
    Broken("directory", _directory, "a directory, not a dataset file"),
    Broken("empty file", _raw(b""), "not a readable ugw-dataset HDF5 file"),
    Broken("text file", _raw(b"time,signal\n0,1\n"), "not a readable ugw-dataset HDF5 file"),
    Broken("signature only", _raw(b"\x89HDF\r\n\x1a\n"), "not a readable ugw-dataset HDF5"),
    Broken("cut in half", _raw(lambda d: truncated(d, len(d) // 2)), "truncated"),
    Broken("last byte cut", _raw(lambda d: truncated(d, len(d) - 1)), "truncated"),
    Broken("superblock flipped", _raw(lambda d: flipped(d, [20], [3])), "corrupted"),
    Broken("HDF5 without attributes", lambda d: _bare_hdf5(d / "bare.h5"),
           "missing root attribute 'format'"),
    # format and version
    Broken("wrong format name", _mutated(_attr("format", "ugw-dataset-v2")), "'format'"),
    Broken("format not a string", _mutated(_attr("format", np.array([1, 2]))), "'format'"),
    Broken("missing format", _mutated(_drop_attr("format")), "missing root attribute 'format'"),
    Broken("version 2", _mutated(_attr("version", 2)), "'version' must be 1"),
    Broken("version as text", _mutated(_attr("version", "1")), "'version' must be 1"),
    Broken("version as float", _mutated(_attr("version", 1.0)), "'version' must be 1"),
    # root attributes
    Broken("missing sampling_rate", _mutated(_drop_attr("sampling_rate")),
           "missing root attribute 'sampling_rate'"),
    Broken("negative sampling_rate", _mutated(_attr("sampling_rate", -1.25e6)),
           "sampling_rate"),
    Broken("NaN center_frequency", _mutated(_attr("center_frequency", np.nan)),
           "center_frequency"),
    Broken("inf plate_thickness", _mutated(_attr("plate_thickness", np.inf)),
           "plate_thickness"),
    Broken("sampling_rate as text", _mutated(_attr("sampling_rate", "fast")), "sampling_rate"),
    Broken("sampling_rate as array", _mutated(_attr("sampling_rate", [1.0, 2.0])),
           "sampling_rate"),
    Broken("fractional cycles", _mutated(_attr("cycles", 2.5)), "'cycles'"),
    Broken("zero cycles", _mutated(_attr("cycles", 0)), "cycles"),
    Broken("material not text", _mutated(_attr("material", 7)), "'material'"),
    Broken("sensor_offset of 3", _mutated(_attr("sensor_offset", [0.3, 0.0, 0.0])),
           "sensor_offset"),
    Broken("sensor_offset NaN", _mutated(_attr("sensor_offset", [np.nan, 0.0])),
           "sensor_offset"),
    Broken("created not ISO 8601", _mutated(_attr("created", "last Tuesday")), "'created'"),
    Broken("missing description", _mutated(_drop_attr("description")), "'description'"),
    Broken("zero transverse_velocity", _mutated(_attr("transverse_velocity", 0.0)),
           "transverse_velocity"),
    # datasets: presence, dtypes, shapes
    Broken("missing excitation", _mutated(lambda f: f.__delitem__("excitation")),
           "missing dataset /excitation"),
    Broken("excitation is a group", _mutated(_file_as_group("excitation")),
           "/excitation must be a dataset"),
    Broken("empty excitation", _mutated(_replace("excitation", np.zeros(0))), "/excitation"),
    Broken("NaN excitation", _mutated(_replace("excitation", np.full(3, np.nan))),
           "/excitation"),
    Broken("missing measurements", _mutated(lambda f: f.__delitem__("measurements")),
           "missing group /measurements"),
    Broken("measurements is a dataset",
           _mutated(lambda f: (f.__delitem__("measurements"), f.create_dataset(
               "measurements", data=np.zeros(3)))), "/measurements"),
    Broken("missing time", _mutated(lambda f: f.__delitem__("measurements/time")),
           "missing dataset /measurements/time"),
    Broken("integer time", _mutated(_replace("measurements/time", np.arange(N_ROWS))),
           "/measurements/time must be float64"),
    Broken("float32 time", _mutated(_replace("measurements/time",
                                             np.arange(N_ROWS, dtype=np.float32))),
           "/measurements/time must be float64"),
    Broken("2-D time", _mutated(_replace("measurements/time", np.zeros((N_ROWS, 1)))),
           "/measurements/time must have shape [N]"),
    Broken("float64 signal",
           _mutated(_replace("measurements/signal", np.zeros((N_ROWS, N_SAMPLES)))),
           "/measurements/signal must be float32"),
    Broken("complex signal", _mutated(_replace("measurements/signal",
                                               np.zeros((N_ROWS, N_SAMPLES), np.complex64))),
           "/measurements/signal must be float32"),
    Broken("1-D signal", _mutated(_replace("measurements/signal",
                                           np.zeros(N_ROWS, np.float32))),
           "/measurements/signal must have shape"),
    Broken("signal of 0 samples", _mutated(_replace("measurements/signal",
                                                    np.zeros((N_ROWS, 0), np.float32))),
           "no samples"),
    Broken("pose of width 2", _mutated(_replace("measurements/pose", np.zeros((N_ROWS, 2)))),
           "/measurements/pose must have shape [N, 3]"),
    Broken("string odometry", _mutated(_replace("measurements/odometry",
                                                np.array([["a"] * 3] * N_ROWS, "S1"))),
           "/measurements/odometry must be float64"),
    Broken("pose rows missing", _mutated(_replace("measurements/pose", np.zeros((2, 3)))),
           "/measurements/pose has 2 rows"),
    Broken("signal declares 10^9 rows", _mutated(_huge_signal), "declares shape"),
    # values
    Broken("time decreasing", _mutated(_row("measurements/time", 3, 0.1)), "non-decreasing"),
    Broken("NaN time mid-file", _mutated(_row("measurements/time", 1, np.nan)),
           "/measurements/time contains NaN"),
    Broken("inf time", _mutated(_row("measurements/time", N_ROWS - 1, np.inf)),
           "/measurements/time contains NaN or inf"),
    Broken("NaN in a signal row", _mutated(_row("measurements/signal", 4,
                                                np.full(N_SAMPLES, np.nan))),
           "/measurements/signal row 4"),
    Broken("pose row partly NaN", _mutated(_row("measurements/pose", 0, [0.1, np.nan, 0.0])),
           "/measurements/pose row 0"),
    Broken("inf in odometry", _mutated(_row("measurements/odometry", 5, [np.inf, 0.0, 0.0])),
           "/measurements/odometry row 5"),
    # ground truth
    Broken("ground truth without corners",
           _mutated(lambda f: f["ground_truth"].attrs.__delitem__("corners")),
           "missing attribute 'corners'"),
    Broken("three corners", _mutated(lambda f: f["ground_truth"].attrs.__setitem__(
        "corners", CORNERS[:3])), "corners"),
    Broken("clockwise corners", _mutated(lambda f: f["ground_truth"].attrs.__setitem__(
        "corners", CORNERS[::-1])), "/ground_truth corners"),
    Broken("NaN corner", _mutated(lambda f: f["ground_truth"].attrs.__setitem__(
        "corners", np.where(CORNERS == 1.7, np.nan, CORNERS))), "corners"),
]


CONFIGS: list[tuple[str, bytes, str]] = [
    # (name, file content, text the ConfigError must contain besides the file name)
    ("wrong type", b"[mapping]\nbeta = 'low'\n", "mapping.beta: expected float"),
    ("bool for float", b"[explorer]\nalpha = true\n", "explorer.alpha: expected float"),
    ("float for int", b"[signal]\ncycles = 2.0\n", "signal.cycles: expected int"),
    ("date for float", b"[plate]\nwidth = 1979-05-27\n", "plate.width: expected float"),
    ("array for float", b"[plate]\nwidth = [1.7]\n", "plate.width: expected float"),
    ("out of range", b"[mapping]\nbeta = 0.5\n", "mapping.beta: must be < 0.5"),
    ("below range", b"[explorer]\ns_exp = 0.0\n", "explorer.s_exp: must be > 0"),
    ("unknown key", b"[mapping]\nbetta = 0.2\n", "mapping.betta: unknown key"),
    ("unknown section", b"[mapper]\nbeta = 0.2\n", "unknown section or key 'mapper'"),
    ("key outside sections", b"beta = 0.2\n", "unknown section or key 'beta'"),
    ("sub-table", b"[mapping.grid]\ncell = 1\n", "mapping.grid: unknown key"),
    ("section not a table", b"mapping = 3\n", "[mapping] must be a table"),
    ("array of tables", b"[[mapping]]\nbeta = 0.1\n", "[mapping] must be a table"),
    ("NaN", b"[mapping]\nsigma = nan\n", "mapping.sigma: must be finite"),
    ("inf", b"[explorer]\nstart_x = inf\n", "explorer.start_x: must be finite"),
    ("-inf", b"[explorer]\nstart_y = -inf\n", "explorer.start_y: must be finite"),
    ("huge int for float", b"[sensing]\na0_weight = 1" + b"0" * 400 + b"\n",
     "sensing.a0_weight: must be finite"),
    ("huge int for int", b"[mapping]\ndoa_refresh = 1" + b"0" * 400 + b"\n",
     "mapping.doa_refresh: must be <= 1000"),
    ("huge seed", b"seed = 1" + b"0" * 30 + b"\n", "seed: must be <="),
    ("negative seed", b"seed = -1\n", "seed: must be >= 0"),
    ("seed as text", b"seed = 'zero'\n", "seed: expected int"),
    ("bad choice", b"[robot]\nkind = 'tank'\n", "robot.kind: must be one of"),
    ("window order", b"[sensing]\ncrosstalk_window_start = 2e-4\ncrosstalk_window_end = 1e-4\n",
     "sensing.crosstalk_window_start: must be <= crosstalk_window_end"),
    ("plate too large", b"[plate]\nwidth = 1e308\n", "plate.width: must be <= 1000"),
    ("not TOML", b"[mapping\nbeta = 0.1\n", "not valid TOML"),
    ("NUL byte", b"seed = 1\x00\n", "not valid TOML"),
    ("not UTF-8", b"[mapping]\nbeta = 0.1 # \xff\xfe\n", "not UTF-8 text (byte 0xff"),
    ("UTF-16", "[mapping]\nbeta = 0.1\n".encode("utf-16"), "not UTF-8 text"),
    ("nested too deeply", b"a = " + b"[" * 50000 + b"]" * 50000 + b"\n", "not valid TOML"),
    ("binary", bytes(range(256)), "not"),
]
