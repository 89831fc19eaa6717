"""Broken dataset files: every file of the corpus gets its one-line DatasetError naming the
file and the field; random truncation and bit flips never crash, hang or read as wrong data."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from corpus import DATASETS, META, N_ROWS, N_SAMPLES, Broken, flipped, truncated, write_valid
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ugw_slam.core.errors import DatasetError
from ugw_slam.io.dataset import DatasetWriter, read_dataset
from ugw_slam.io.measurement import Measurement
from ugw_slam.offline import process_dataset

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, object]:
    path = write_valid(tmp_path_factory.mktemp("good") / "good.h5")
    return path.read_bytes(), read_dataset(path)


@pytest.mark.parametrize("broken", DATASETS, ids=[b.name for b in DATASETS])
def test_every_corpus_file_gets_its_error(tmp_path: Path, broken: Broken) -> None:
    path = broken.build(tmp_path)
    with pytest.raises(DatasetError) as info:
        read_dataset(path)
    text = str(info.value)
    assert text.startswith(f"{path}: "), text
    assert broken.message in text, text
    assert "\n" not in text and len(text) < 400


def test_corpus_is_broad() -> None:
    assert len(DATASETS) >= 50 and len({b.name for b in DATASETS}) == len(DATASETS)


@SETTINGS
@given(st.floats(0.0, 1.0, exclude_max=True))
def test_any_truncation_is_reported(tmp_path: Path, good: tuple[bytes, object],
                                    share: float) -> None:
    data = good[0]
    path = tmp_path / "cut.h5"
    path.write_bytes(truncated(data, int(share * len(data))))
    with pytest.raises(DatasetError, match=r"truncated|not a readable"):
        read_dataset(path)


def _same_numbers(a: object, b: object) -> bool:
    arrays = ("excitation", "time", "signal", "pose", "odometry", "ground_truth_corners")
    numbers = ("sampling_rate", "center_frequency", "cycles", "plate_thickness",
               "sensor_offset", "longitudinal_velocity", "transverse_velocity")
    return (all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in arrays)
            and all(getattr(a.meta, k) == getattr(b.meta, k) for k in numbers))


@settings(SETTINGS, max_examples=150)
@given(st.lists(st.tuples(st.integers(0, 2**31), st.integers(0, 7)), min_size=1, max_size=3))
def test_bit_flips_are_caught_or_harmless(tmp_path: Path, good: tuple[bytes, object],
                                          flips: list[tuple[int, int]]) -> None:
    """Metadata is checksummed by the HDF5 1.10 format and data chunks by Fletcher-32: a
    flipped bit either raises DatasetError or sits in unused bytes; numbers never change.
    (The text of string attributes is stored without a checksum: see docs/reliability.md.)"""
    data, reference = good
    path = tmp_path / "flipped.h5"
    path.write_bytes(flipped(data, [o for o, _ in flips], [b for _, b in flips]))
    try:
        ds = read_dataset(path)
    except DatasetError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)
        return
    assert _same_numbers(ds, reference)


def test_writer_checksums_every_chunk(tmp_path: Path) -> None:
    path = write_valid(tmp_path / "w.h5")
    with h5py.File(path) as f:
        for name in ("excitation", "measurements/time", "measurements/signal",
                     "measurements/pose", "measurements/odometry"):
            assert f[name].fletcher32, name


def test_nan_poses_are_unknown_rows(tmp_path: Path) -> None:
    """docs/dataset-format.md: a NaN pose row means 'no tracker pose'; it reads as None, and the
    ground-truth backend, which needs tracker poses, refuses a file that has none."""
    path = tmp_path / "untracked.h5"
    rng = np.random.default_rng(1)
    with DatasetWriter(path, META, np.hanning(9)) as w:
        for i in range(4):
            w.append(Measurement(float(i), rng.normal(size=2000), pose=None,
                                 odometry=rng.normal(size=3)))
    ds = read_dataset(path)
    assert len(ds) == 4 and np.isnan(ds.pose).all()
    assert all(m.pose is None and m.odometry is not None for m in ds)
    with pytest.raises(DatasetError, match=f"{path}: /measurements/pose has no tracker pose"):
        process_dataset(ds)
    mixed = read_dataset(write_valid(tmp_path / "mixed.h5"))
    assert [m.pose is None for m in mixed] == [i == 2 for i in range(N_ROWS)]


@pytest.mark.parametrize(("field", "measurement", "message"), [
    ("time", Measurement("0.5", np.zeros(N_SAMPLES)), "time must be a number"),
    ("time", Measurement(complex(1, 1), np.zeros(N_SAMPLES)), "time must be a number"),
    ("time", Measurement(np.nan, np.zeros(N_SAMPLES)), "finite and non-decreasing"),
    ("signal", Measurement(1.0, np.array(["a"] * N_SAMPLES)), "signal must be real numbers"),
    ("signal", Measurement(1.0, np.zeros(N_SAMPLES, complex)), "signal must be real numbers"),
    ("signal", Measurement(1.0, np.zeros(N_SAMPLES, bool)), "signal must be real numbers"),
    ("signal", Measurement(1.0, np.zeros((2, N_SAMPLES))), "finite 1-D array"),
    ("signal", Measurement(1.0, np.full(N_SAMPLES, np.inf)), "finite 1-D array"),
    ("pose", Measurement(1.0, np.zeros(N_SAMPLES), pose=["x", "y", "z"]),
     "pose must be real numbers"),
    ("pose", Measurement(1.0, np.zeros(N_SAMPLES), pose=[0.0, np.nan, 0.0]),
     "pose must be None or 3 finite"),
])
def test_writer_rejects_bad_measurements(tmp_path: Path, field: str, measurement: Measurement,
                                         message: str) -> None:
    path = tmp_path / "w.h5"
    with DatasetWriter(path, META, np.hanning(9), n_samples=N_SAMPLES) as w:
        w.append(Measurement(0.0, np.ones(N_SAMPLES)))
        with pytest.raises(DatasetError, match=message) as info:
            w.append(measurement)
        assert str(info.value).startswith(f"{path}: ")
        assert len(w) == 1
    assert len(read_dataset(path)) == 1            # the good row survives the bad appends


@pytest.mark.parametrize(("kw", "message"), [
    ({"excitation": ["a", "b"]}, "excitation must be real numbers"),
    ({"excitation": []}, "excitation must be a non-empty"),
    ({"ground_truth_corners": [[0, 0], [0, 1], [1, 1], [1, 0]]}, "ground_truth corners"),
    ({"n_samples": 0}, "n_samples"),
    ({"n_samples": 2.5}, "n_samples"),
])
def test_writer_rejects_bad_arguments(tmp_path: Path, kw: dict, message: str) -> None:
    args = {"excitation": np.hanning(9), **kw}
    with pytest.raises(DatasetError, match=message):
        DatasetWriter(tmp_path / "w.h5", META, args.pop("excitation"), **args)
    assert not (tmp_path / "w.h5").exists()
