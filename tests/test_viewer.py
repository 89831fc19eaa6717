"""The Rerun viewer of `ugw explore`, `ugw live` and `ugw record`: the recording written by
--save-view, read back, against the run; the flags without the `viz` extra; a viewer that
fails mid-run."""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from explorer.cli.main import main
from explorer.experiments.viewer import GRID_EVERY, METRICS
from ugw_slam.io.dataset import read_dataset

#: the run: a small plate, the exploration capped at 1.2 m (about 60 measurements)
PLATE = ["--plate", "0.8x0.6", "--start", "0.3,0.3", "--seed", "3"]
PER_MEASUREMENT = ("/world/path", "/world/sensor", "/world/echo", "/echo/signal",
                   "/echo/echoes", "/metrics/coverage", "/metrics/position_error_m")


def capped(tmp_path: Path, metres: float) -> list[str]:
    cfg = tmp_path / "cap.toml"
    cfg.write_text(f"[explorer]\nmax_distance = {metres}\n")
    return ["--config", str(cfg)]


def read_rows(path: Path) -> dict[str, dict[str, list]]:
    """Temporal rows of every entity of an .rrd, columns by name (None where a row has no
    such column), in measurement order."""
    import rerun as rr

    records: dict[str, list[dict]] = defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            batch = chunk.to_record_batch()
            records[chunk.entity_path] += batch.drop_columns(
                [n for n in batch.schema.names if n == "log_time"]).to_pylist()
    out = {}
    for entity, rows in records.items():
        rows.sort(key=lambda row: row["measurement"])
        names = {name for row in rows for name in row}
        out[entity] = {name: [row.get(name) for row in rows] for name in names}
    return defaultdict(dict, out)


def test_explore_recording_matches_the_run(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    rrd, out = tmp_path / "run.rrd", tmp_path / "out"
    assert main(["explore", *PLATE, *capped(tmp_path, 1.2), "--no-gif", "--save-view",
                 str(rrd), "--out", str(out)]) == 0
    data = json.loads((out / "result.json").read_text())
    steps, trace = data["steps"], data["trace"]
    assert data["stopped_because"] == "max_distance" and 40 <= steps <= 80
    rows = read_rows(rrd)
    for entity in PER_MEASUREMENT:   # one row per measurement, on both timelines
        assert rows[entity]["measurement"] == list(range(1, steps + 1)), entity
        assert rows[entity]["distance_mm"] == [round(1000 * d) for d in trace["distance_m"]]
    assert [v[0] for v in rows["/metrics/coverage"]["Scalars:scalars"]] == trace["coverage"]
    # the newest path segment ends at the believed sensor of the result's trace
    ends = [strip[0][-1] for strip in rows["/world/path"]["LineStrips2D:strips"]]
    np.testing.assert_allclose(ends, trace["sensor_xy"], atol=1e-6)   # float32 in Rerun
    signal = rows["/echo/signal"]["LineStrips2D:strips"][-1]
    assert len(signal) == 2 and len(signal[0]) == 800   # z'(r) and z(r) on the r grid
    # echoes: the first one is the result's echo trace (float32), circles and lines alike
    first = [s[0][0] for s in rows["/world/echo"]["Ellipses2D:half_sizes"]]
    np.testing.assert_allclose(first, trace["echo_m"], rtol=1e-6)
    assert [len(s) for s in rows["/echo/echoes"]["LineStrips2D:strips"]] == [
        len(c) for c in rows["/world/echo"]["Ellipses2D:centers"]]
    # plans: logged when they change; the grid after every new plan and at least every
    # GRID_EVERY measurements
    replans = dict(zip(rows["/metrics/replans"]["measurement"],
                       (v[0] for v in rows["/metrics/replans"]["Scalars:scalars"]),
                       strict=True))
    assert max(replans.values()) == data["replans"] >= 10
    expected, last = [], -GRID_EVERY
    for step in range(1, steps + 1):
        if step in replans or step - last >= GRID_EVERY:
            expected.append(step)
            last = step
    assert rows["/world/grid"]["measurement"] == [*expected, steps]   # and the final grid
    assert rows["/world/grid"]["Transform3D:scale"][0] == [pytest.approx([0.01, 0.01, 1.0])]
    for entity in ("/world/frontiers", "/world/goal", "/world/plan", "/world/plate/estimate"):
        assert 1 <= len(rows[entity]["measurement"]) <= data["replans"] + 1, entity
    # after the run no goal is pursued: the last rows of the goal and its path clear them
    assert rows["/world/goal"]["Points2D:positions"][-1] is None
    assert rows["/world/goal"]["measurement"][-1] == steps
    assert len(rows["/world/plate/true"]["measurement"]) == 1
    assert {f"/metrics/{m}" for m in METRICS} - {"/metrics/in_plate_area_m2"} <= set(rows)


def test_record_keeps_recording_when_the_viewer_fails(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    rr = pytest.importorskip("rerun")
    import explorer.experiments.viewer as viewer

    monkeypatch.setattr(viewer, "SEND_EVERY", 0.0)   # send the rows of every measurement
    calls = [0]
    send = rr.RecordingStream.send_columns

    def failing(self: object, *args: object, **kwargs: object) -> None:
        calls[0] += 1
        if calls[0] == 30:   # mid-run: the 4th measurement (8 entities each)
            raise RuntimeError("viewer gone")
        send(self, *args, **kwargs)

    monkeypatch.setattr(rr.RecordingStream, "send_columns", failing)
    goals = tmp_path / "goals.csv"
    goals.write_text("0.3,0.2\n0.3,0.4\n")
    out = tmp_path / "rec"
    assert main(["record", "--plate", "0.9x0.6", "--no-figures", "--goals", str(goals),
                 "--save-view", str(tmp_path / "rec.rrd"), "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "viewer" in line]
    assert err == ["ugw: viewer: viewer gone; the run goes on without it"]
    data = json.loads((out / "result.json").read_text())
    assert data["stopped_because"] == "path_done" and data["steps"] >= 15
    assert len(read_dataset(out / "dataset.h5")) == data["steps"]
    assert calls[0] == 30   # switched off after the failure


@pytest.mark.parametrize("command", ["explore", "live", "record"])
@pytest.mark.parametrize("flag", [["--view"], ["--save-view", "run.rrd"]])
def test_flags_without_the_extra_are_usage_errors(
        command: str, flag: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)   # import rerun fails
    with pytest.raises(SystemExit) as exc:
        main([command, *flag, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag[0] in err[0] and 'pip install -e ".[viz]"' in err[0]
    assert not (tmp_path / "out").exists()   # refused before the run


def test_save_view_refuses_an_existing_or_unwritable_file(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("rerun")
    rrd = tmp_path / "old.rrd"
    rrd.write_bytes(b"earlier recording")
    assert main(["explore", "--save-view", str(rrd), "--out", str(tmp_path / "a")]) == 1
    assert "--save-view file exists" in capsys.readouterr().err
    assert rrd.read_bytes() == b"earlier recording"
    bad = tmp_path / "missing" / "run.rrd"
    assert main(["explore", "--save-view", str(bad), "--out", str(tmp_path / "b")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "viewer:" in err[0] and "No such file or directory" in err[0]
    assert not (tmp_path / "b").exists()
