"""`ugw export --to bag`: the bags of an explore run and of the shipped sample, read back with
rosbags' reader and checked against what the run itself held (docs/ros.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from explorer.cli.main import main
from ugw_slam.evaluation.trajectory import read_tum

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "datasets" / "sample_lawnmower" / "sample_lawnmower.h5"
#: a quick exploration (about 2 s, some 200 measurements)
SMALL_RUN = ["--plate", "0.8x0.6:10:0.2,0.1", "--start", "0.3,0.3", "--strategy", "closest",
             "--seed", "3", "--no-gif"]
PER_MEASUREMENT = {
    "/tf": "tf2_msgs/msg/TFMessage", "/estimate/pose": "geometry_msgs/msg/PoseStamped",
    "/estimate/path": "nav_msgs/msg/Path", "/record": "std_msgs/msg/Float32MultiArray",
    "/echoes": "std_msgs/msg/Float32MultiArray",
    "/echoes/circles": "visualization_msgs/msg/MarkerArray"}
TRUTH = {"/truth/pose": "geometry_msgs/msg/PoseStamped", "/truth/path": "nav_msgs/msg/Path"}
PER_GRID = {"/map": "nav_msgs/msg/OccupancyGrid",
            "/plate/estimate": "visualization_msgs/msg/MarkerArray"}
PLANNER = {"/frontiers": "visualization_msgs/msg/MarkerArray",
           "/goal": "visualization_msgs/msg/MarkerArray"}
ONCE = {"/tf_static": "tf2_msgs/msg/TFMessage", "/plate/true": "visualization_msgs/msg/MarkerArray",
        "/estimate/final_path": "nav_msgs/msg/Path"}
NO_HEADER = {"/record", "/echoes"}


def read_bag(path: Path) -> tuple[dict[str, str], dict[str, list]]:
    """{topic: type} and {topic: [(time ns, message), ...]} of a bag."""
    types: dict[str, str] = {}
    messages: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, t, raw in reader.messages():
            messages.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return types, messages


def stamp(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def path_poses(msg) -> np.ndarray:
    """(N, 4) time, x, y, yaw of a nav_msgs/Path."""
    return np.array([[stamp(p.header), p.pose.position.x, p.pose.position.y,
                      2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w)]
                     for p in msg.poses])


def expected_cells(probability: np.ndarray) -> np.ndarray:
    """docs/ros.md: round(100·p), and −1 where p is exactly the prior 0.5."""
    return np.where(probability == 0.5, -1, np.round(100 * probability)).astype(int)


def check_frames(messages: dict[str, list]) -> None:
    """Every header in the map frame; TF map → plate, base_link → sensor, map → base_link."""
    for topic, items in messages.items():
        for _, msg in items:
            if topic in NO_HEADER:
                assert not hasattr(msg, "header")
            elif topic in ("/tf", "/tf_static"):
                pairs = [(t.header.frame_id, t.child_frame_id) for t in msg.transforms]
                assert pairs == ([("map", "plate"), ("base_link", "sensor")]
                                 if topic == "/tf_static" else [("map", "base_link")])
            elif hasattr(msg, "markers"):
                assert {m.header.frame_id for m in msg.markers} == {"map"}, topic
            else:
                assert msg.header.frame_id == "map", topic


@pytest.fixture(scope="module")
def explored(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """`ugw explore` then `ugw export`, with the run's own LoopState captured on the way."""
    import explorer.sim.run as sim_run

    seen: dict = {"replans": [], "records": []}
    original = sim_run.run_exploration

    def spy(config, *, observer=None, **kwargs):
        def watch(state):
            observer(state)
            seen["state"] = state
            seen["replans"].append(state.replans)
            if len(seen["records"]) < 3:
                seen["records"].append(np.array(state.record, dtype=np.float32))
        return original(config, observer=watch, **kwargs)

    base = tmp_path_factory.mktemp("explore")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sim_run, "run_exploration", spy)
        assert main(["explore", *SMALL_RUN, "--out", str(base / "run")]) == 0
    assert main(["export", str(base / "run"), "--to", "bag", "--out", str(base / "bag")]) == 0
    types, messages = read_bag(base / "bag" / "bag")
    return {"run": base / "run", "out": base / "bag", "types": types, "messages": messages,
            **seen}


def test_explore_bag_topics_counts_and_frames(explored: dict) -> None:
    result = json.loads((explored["run"] / "result.json").read_text())
    n = result["steps"]
    assert n > 100 and len(explored["replans"]) == n
    # one grid at the first measurement after each plan change, one more at the end
    changes = int(np.count_nonzero(np.diff([0, *explored["replans"]])))
    grids = changes + (explored["replans"][-1] == explored["replans"][-2])
    assert grids > 20
    want = {**{t: (ty, n) for t, ty in {**PER_MEASUREMENT, **TRUTH}.items()},
            **{t: (ty, grids) for t, ty in {**PER_GRID, **PLANNER}.items()},
            **{t: (ty, 1) for t, ty in ONCE.items()}}
    got = {t: (explored["types"][t], len(m)) for t, m in explored["messages"].items()}
    assert got == want
    summary = json.loads((explored["out"] / "result.json").read_text())
    assert summary["n_measurements"] == n and summary["n_grids"] == grids
    assert {t: (s["type"], s["count"]) for t, s in summary["topics"].items()} == want
    check_frames(explored["messages"])
    times = [t for items in explored["messages"].values() for t, _ in items]
    # measurement k at k · measure_step / max_speed = k · 0.02 m / 0.1 m/s
    assert min(times) == 0 and max(times) == round((n - 1) * 0.2 * 1e9)


def test_explore_bag_last_grid_is_the_runs_final_grid(explored: dict) -> None:
    mapper = explored["state"].mapper
    grid = explored["messages"]["/map"][-1][1]
    ny, nx = mapper.spec.shape
    assert (grid.info.height, grid.info.width) == (ny, nx)
    assert grid.info.resolution == pytest.approx(mapper.spec.cell)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == \
        pytest.approx(mapper.spec.origin, abs=1e-12)
    cells = np.asarray(grid.data, dtype=int).reshape(ny, nx)
    np.testing.assert_array_equal(cells, expected_cells(mapper.probability))
    assert np.count_nonzero(cells == -1) > 0 and np.count_nonzero(cells == 0) > 0


def test_explore_bag_paths_records_and_echoes(explored: dict) -> None:
    msgs = explored["messages"]
    times, poses = read_tum(explored["run"] / "trajectory.tum")
    tum = np.column_stack([times, poses])
    for topic in ("/estimate/path", "/estimate/final_path"):
        got = path_poses(msgs[topic][-1][1])
        np.testing.assert_allclose(got[:, :3], tum[:, :3], rtol=0, atol=1e-8)
        np.testing.assert_allclose(np.angle(np.exp(1j * (got[:, 3] - tum[:, 3]))), 0,
                                   atol=1e-8)
    assert len(msgs["/estimate/path"][10][1].poses) == 11
    result = json.loads((explored["run"] / "result.json").read_text())
    true = path_poses(msgs["/truth/path"][-1][1])
    np.testing.assert_allclose(true[:, 1:3], result["trace"]["sensor_xy"], rtol=0, atol=0)
    for k, record in enumerate(explored["records"]):
        msg = msgs["/record"][k][1]
        assert msg.layout.dim[0].label == "samples@1250000Hz" and msg.layout.dim[0].size == 2000
        np.testing.assert_array_equal(msg.data, record)
    for (_, msg), echo in zip(msgs["/echoes"], result["trace"]["echo_m"], strict=True):
        assert msg.layout.dim[0].label == "distance_m"
        if echo is None:
            assert len(msg.data) == 0
        else:
            assert msg.data[0] == np.float32(echo) and len(msg.data) <= 2


def test_sample_dataset_bag(tmp_path: Path) -> None:
    from ugw_slam.offline import process_dataset

    out = tmp_path / "bag"
    assert main(["export", str(SAMPLE), "--to", "bag", "--out", str(out)]) == 0
    types, msgs = read_bag(out / "bag")
    n = 153
    want = {**{t: (ty, n) for t, ty in PER_MEASUREMENT.items()},
            **{t: (ty, 1) for t, ty in {**PER_GRID, **ONCE}.items()}}
    assert {t: (types[t], len(m)) for t, m in msgs.items()} == want
    check_frames(msgs)
    processed = process_dataset(SAMPLE)   # the offline path of `ugw process`, run again
    mapper = processed.mapper
    cells = np.asarray(msgs["/map"][0][1].data, dtype=int).reshape(mapper.spec.shape)
    np.testing.assert_array_equal(cells, expected_cells(mapper.probability))
    got = path_poses(msgs["/estimate/final_path"][0][1])
    np.testing.assert_allclose(got[:, 1:3], processed.trajectory[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 0], processed.times, rtol=0, atol=1e-9)
    corners = [(p.x, p.y) for p in msgs["/plate/true"][0][1].markers[0].points]
    np.testing.assert_allclose(corners[:4], processed.plate_true.corners, rtol=0, atol=0)
    est = [(p.x, p.y) for p in msgs["/plate/estimate"][0][1].markers[0].points]
    np.testing.assert_allclose(est[:4], processed.plate_estimate.corners, rtol=0, atol=0)
    offset = msgs["/tf_static"][0][1].transforms[1].transform.translation
    assert (offset.x, offset.y) == (0.32, 0.0)


def test_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = tmp_path / "notes.h5"
    text.write_text("not HDF5\n")
    (tmp_path / "run").mkdir()
    cases = {tmp_path / "missing": "no such file or directory",
             tmp_path / "run": "no history.h5 in this folder",
             text: "not a readable ugw-dataset HDF5 file"}
    for k, (source, reason) in enumerate(cases.items()):
        out = tmp_path / f"out{k}"
        assert main(["export", str(source), "--to", "bag", "--out", str(out)]) == 1
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and str(source) in err and reason in err, err
        assert not out.exists()


def test_a_history_that_cannot_be_written_warns_once_and_the_run_goes_on(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from explorer.experiments.history import HistoryWriter
    from explorer.sim.run import run_exploration
    from ugw_slam.core.config import Config

    cfg = Config().replace(**{"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
                              "explorer.start_y": 0.3, "explorer.max_distance": 0.3})
    writer = HistoryWriter(tmp_path / "gone" / "history.h5", cfg, (0.0, 0.0), "explore")
    result = run_exploration(cfg, observer=writer)
    assert result.stopped_because == "max_distance" and result.steps > 10
    assert writer.failed is not None and str(tmp_path / "gone") in writer.failed
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ugw: history: ")
    assert not (tmp_path / "gone").exists()
