"""Dataset format v1: round trip, every validation error, and crash safety under SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from ugw_slam.core.errors import DatasetError
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter, read_dataset
from ugw_slam.io.measurement import Measurement

META = DatasetMeta(sampling_rate=1.25e6, center_frequency=100e3, cycles=2,
                   plate_thickness=0.006, material="steel", sensor_offset=(0.32, 0.0),
                   description="unit test", longitudinal_velocity=5900.0)
N_SAMPLES = 64
CORNERS = np.array([[0.0, 0.0], [1.7, 0.0], [1.7, 1.0], [0.0, 1.0]])


def _measurements(n: int, seed: int = 0) -> list[Measurement]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        pose = None if i % 3 == 1 else rng.normal(size=3)
        odo = None if i % 4 == 2 else rng.normal(size=3)
        out.append(Measurement(time=0.5 * i, signal=rng.normal(size=N_SAMPLES), pose=pose,
                               odometry=odo))
    return out


def _write(path: Path, n: int = 7, **kw) -> list[Measurement]:
    ms = _measurements(n)
    with DatasetWriter(path, META, np.hanning(9), ground_truth_corners=CORNERS, **kw) as w:
        for m in ms:
            w.append(m)
        assert len(w) == n
    return ms


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    ms = _write(path)
    ds = read_dataset(path)
    assert len(ds) == 7 and ds.n_samples == N_SAMPLES
    assert ds.meta.sampling_rate == 1.25e6 and ds.meta.cycles == 2
    assert ds.meta.sensor_offset == (0.32, 0.0) and ds.meta.material == "steel"
    assert ds.meta.longitudinal_velocity == 5900.0 and ds.meta.transverse_velocity is None
    np.testing.assert_array_equal(ds.excitation, np.hanning(9))
    np.testing.assert_array_equal(ds.ground_truth_corners, CORNERS)
    for m, r in zip(ms, ds, strict=True):
        assert r.time == m.time
        np.testing.assert_array_equal(r.signal, np.asarray(m.signal, dtype=np.float32))
        for a, b in ((m.pose, r.pose), (m.odometry, r.odometry)):
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
    with h5py.File(path) as f:
        assert f["measurements/signal"].chunks == (1, N_SAMPLES)
        assert f["measurements/signal"].maxshape == (None, N_SAMPLES)
        assert np.isnan(f["measurements/pose"][1]).all()


def test_empty_dataset_reads(tmp_path: Path) -> None:
    path = tmp_path / "empty.h5"
    DatasetWriter(path, META, [1.0]).close()
    assert len(read_dataset(path)) == 0


def test_writer_rejects_bad_appends(tmp_path: Path) -> None:
    with DatasetWriter(tmp_path / "w.h5", META, [1.0], n_samples=4) as w:
        w.append(Measurement(1.0, np.zeros(4)))
        with pytest.raises(DatasetError, match="non-decreasing"):
            w.append(Measurement(0.5, np.zeros(4)))
        with pytest.raises(DatasetError, match="has 5 samples"):
            w.append(Measurement(2.0, np.zeros(5)))
        with pytest.raises(DatasetError, match="signal must be a finite"):
            w.append(Measurement(2.0, np.array([0.0, np.nan, 0.0, 0.0])))
        with pytest.raises(DatasetError, match="pose must be None or 3"):
            w.append(Measurement(2.0, np.zeros(4), pose=np.zeros(2)))
        assert len(w) == 1
    with pytest.raises(DatasetError, match="dataset file exists; choose another file"):
        DatasetWriter(tmp_path / "w.h5", META, [1.0])
    with pytest.raises(DatasetError, match="sampling_rate"):
        DatasetWriter(tmp_path / "x.h5", DatasetMeta(0.0, 1e5, 2, 0.006, "steel", (0, 0)), [1.0])


def _mutate(path: Path, fn) -> None:
    with h5py.File(path, "a") as f:
        fn(f)


def _set_attr(name, value):
    return lambda f: f.attrs.__setitem__(name, value)


def _replace(name, data):
    def fn(f):
        del f[name]
        f[name] = data
    return fn


def _set_row(name, i, value):
    def fn(f):
        f[name][i] = value
    return fn


BAD = [
    (_set_attr("format", "other"), "'format' must be 'ugw-dataset'"),
    (_set_attr("version", 2), "'version' must be 1"),
    (_set_attr("version", 1.0), "'version' must be 1"),
    (lambda f: f.attrs.__delitem__("sampling_rate"), "missing root attribute 'sampling_rate'"),
    (_set_attr("sampling_rate", -1.0), "sampling_rate"),
    (_set_attr("center_frequency", "x"), "center_frequency"),
    (_set_attr("cycles", 2.5), "'cycles' must be an integer"),
    (_set_attr("plate_thickness", np.nan), "plate_thickness"),
    (_set_attr("material", 3), "'material' must be a string"),
    (_set_attr("sensor_offset", [1.0, 2.0, 3.0]), "sensor_offset"),
    (lambda f: f.attrs.__delitem__("description"), "'description'"),
    (_set_attr("created", "yesterday"), "'created' must be ISO 8601"),
    (_set_attr("transverse_velocity", 0.0), "transverse_velocity"),
    (lambda f: f.__delitem__("excitation"), "missing dataset /excitation"),
    (_replace("excitation", np.ones(3, np.float32)), "/excitation must be float64"),
    (lambda f: f.__delitem__("measurements"), "missing group /measurements"),
    (_replace("measurements/time", np.arange(7, dtype=np.int64)), "time must be float64"),
    (_replace("measurements/time", np.zeros((7, 1))), "time must have shape"),
    (_replace("measurements/time", np.arange(5.0)), "has 7 rows but /measurements/time has 5"),
    (_replace("measurements/signal", np.zeros((7, N_SAMPLES))), "signal must be float32"),
    (_replace("measurements/pose", np.zeros((7, 2))), "pose must have shape"),
    (_replace("measurements/odometry", np.zeros((7, 3), np.float32)), "odometry must be float64"),
    (_set_row("measurements/time", 3, 0.1), "time must be non-decreasing"),
    (_set_row("measurements/time", 6, np.inf), "time contains NaN"),
    (_set_row("measurements/signal", 2, np.full(N_SAMPLES, np.nan)), "signal row 2"),
    (_set_row("measurements/pose", 0, [0.0, np.nan, 0.0]), "pose row 0"),
    (_set_row("measurements/odometry", 0, [np.inf, 0.0, 0.0]), "odometry row 0"),
    (lambda f: f["ground_truth"].attrs.__setitem__("corners", np.zeros((3, 2))),
     "ground_truth corners"),
    (lambda f: f["ground_truth"].attrs.__delitem__("corners"), "missing attribute 'corners'"),
]


@pytest.mark.parametrize(("mutate", "message"), BAD, ids=[m for _, m in BAD])
def test_reader_rejects(tmp_path: Path, mutate, message: str) -> None:
    path = tmp_path / "bad.h5"
    _write(path)
    _mutate(path, mutate)
    with pytest.raises(DatasetError, match=str(path)) as info:
        read_dataset(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_in_flight_measurement_is_dropped(tmp_path: Path) -> None:
    """A kill inside append: rows written before their time, or a time row never written."""
    path = tmp_path / "inflight.h5"
    _write(path)
    with h5py.File(path, "a") as f:
        for name in ("signal", "pose"):
            f["measurements"][name].resize(8, axis=0)
    assert len(read_dataset(path)) == 7
    with h5py.File(path, "a") as f:
        f["measurements/odometry"].resize(8, axis=0)
        f["measurements/time"].resize(8, axis=0)
        assert np.isnan(f["measurements/time"][7])
    ds = read_dataset(path)
    assert len(ds) == 7 and ds.signal.shape == (7, N_SAMPLES) and ds.time[-1] == 3.0


def test_reader_rejects_missing_truncated_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such dataset file"):
        read_dataset(tmp_path / "none.h5")
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(DatasetError, match="corrupted, truncated"):
        read_dataset(text)
    path = tmp_path / "full.h5"
    _write(path, n=40)
    data = path.read_bytes()
    for keep in (len(data) // 2, len(data) - 200):
        cut = tmp_path / f"cut{keep}.h5"
        cut.write_bytes(data[:keep])
        with pytest.raises(DatasetError, match=f"{cut}.*truncated"):
            read_dataset(cut)


RECORDER = textwrap.dedent("""
    import sys
    import numpy as np
    from ugw_slam.io.dataset import DatasetMeta, DatasetWriter
    from ugw_slam.io.measurement import Measurement
    meta = DatasetMeta(1.25e6, 100e3, 2, 0.006, "steel", (0.32, 0.0))
    with DatasetWriter(sys.argv[1], meta, np.ones(5), n_samples=2000) as w:
        i = 0
        while True:
            w.append(Measurement(float(i), np.full(2000, i, np.float32), pose=[i, -i, 0.0]))
            print(i, flush=True)
            i += 1
""")


@pytest.mark.parametrize("kill_after", [5, 60])
def test_sigkill_keeps_every_flushed_record(tmp_path: Path, kill_after: int) -> None:
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER, str(path)], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.stdout is not None
    flushed = -1
    try:
        while flushed < kill_after:
            line = proc.stdout.readline()
            assert line, "recorder exited early"
            flushed = int(line)
        os.kill(proc.pid, signal.SIGKILL)  # the recorder is mid-loop, writing the next records
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    ds = read_dataset(path)
    print(f"flushed before kill: {flushed + 1}, read back after kill: {len(ds)}")
    assert len(ds) >= flushed + 1
    idx = np.arange(len(ds), dtype=float)
    np.testing.assert_array_equal(ds.time, idx)
    np.testing.assert_array_equal(ds.signal, np.repeat(idx[:, None], 2000, axis=1))
    np.testing.assert_array_equal(ds.pose[:, 0], idx)
