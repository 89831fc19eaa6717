"""Exploration in SLAM mode: drifting wheel odometry, no tracker, the pose backend corrects."""

import json

import numpy as np
import pytest

from explorer.cli.main import main
from explorer.sim.robot import WheelOdometry
from explorer.sim.run import build, result_of, run_exploration
from ugw_slam.core.config import BackendConfig, Config
from ugw_slam.core.geometry import sensor_position
from ugw_slam.evaluation.echo_accuracy import OutlierPipeline
from ugw_slam.evaluation.trajectory import read_tum
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.sensing.observation import EchoObservation

#: a small plate so that a whole exploration takes a few seconds (as in test_loop.py)
SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3, "seed": 2}


def test_odometry_drift_grows_with_distance():
    """Per-run biases dominate: the along-track error std ≈ 5 % of the distance and the
    heading error std ≈ 2°/m · distance (robot.py model), for 2 cm and 20 cm reporting."""
    cfg = BackendConfig()
    rng = np.random.default_rng(0)
    for step in (0.02, 0.2):
        along, heading = [], []
        for _ in range(2000):
            odo = WheelOdometry(cfg, rng)
            n = int(round(1.0 / step))
            u = np.array([odo.increment((0, 0, 0), (step, 0, 0), rng) for _ in range(n)])
            along.append(u[:, 0].sum() - 1.0)
            heading.append(u[:, 2].sum())
        # σ_t·√(D² + D·ℓ_c) = 0.05·√1.01 at D = 1 m; heading 2°/m·√1.01
        assert np.std(along) == pytest.approx(0.05 * np.sqrt(1.01), rel=0.08)
        assert np.rad2deg(np.std(heading)) == pytest.approx(2.0 * np.sqrt(1.01), rel=0.08)
    still = WheelOdometry(BackendConfig(), rng).increment((1, 2, 0.3), (1, 2, 0.3), rng)
    np.testing.assert_allclose(still, 0.0, atol=1e-12)   # no motion, no drift


@pytest.fixture(scope="module")
def runs():
    return {kind: run_exploration(Config().replace(**SMALL, **{"backend.kind": kind}))
            for kind in ("factor-graph", "dead-reckoning")}


def test_factor_graph_corrects_the_drift(runs):
    fg, dr = runs["factor-graph"].to_json(), runs["dead-reckoning"].to_json()
    # world frame (the frame the targets use); measured: FG 0.47 cm, DR 1.31 cm (seed 2)
    assert fg["ate_rmse_m"] < 0.5 * dr["ate_rmse_m"]
    assert fg["ate_rmse_m"] <= 0.01
    assert fg["max_corner_error_m"] <= 0.02            # measured 1.07 cm
    assert fg["ate_rmse_aligned_m"] <= fg["ate_rmse_m"] + 1e-12
    # safety is judged on the TRUE sensor path (measured 15.6 cm)
    assert runs["factor-graph"].min_edge_distance_m >= 0.05
    assert fg["coverage"] >= 0.8                       # measured 0.875
    assert fg["stopped_because"] == "no_valid_frontier"
    true = np.array(fg["trajectory"]["true"])
    est = np.array(fg["trajectory"]["estimate"])
    assert true.shape == est.shape == (fg["steps"], 3)
    # the trace keeps the true sensor positions (particle: sensor = robot position)
    np.testing.assert_allclose(np.array(fg["trace"]["sensor_xy"]), true[:, :2])


def test_explore_cli_writes_slam_fields_and_tum(tmp_path):
    out = tmp_path / "fg"
    code = main(["explore", "--backend", "factor-graph", "--plate", "0.8x0.6",
                 "--start", "0.3,0.3", "--seed", "2", "--no-gif", "--out", str(out)])
    assert code == 0
    data = json.loads((out / "result.json").read_text())
    assert data["backend"] == "factor-graph"
    for key in ("ate_rmse_m", "max_corner_error_m", "ate_rmse_aligned_m",
                "max_corner_error_aligned_m", "trajectory"):
        assert key in data
    t, poses = read_tum(out / "trajectory.tum")
    _, true = read_tum(out / "trajectory_true.tum")
    assert len(t) == len(poses) == len(true) == data["steps"]
    np.testing.assert_allclose(poses, data["trajectory"]["estimate"], atol=1e-6)


#: these runs were traced with the robot set down facing the plate centre from (0.2, 0.2)
TRACED = {"explorer.start_heading_deg": 24.775}


@pytest.mark.parametrize("seed", [11, 16])
def test_worst_runs_of_the_default_plate(seed):
    """Two runs of `slam_accuracy.py --runs 20 --seed 0` that missed the 2 cm targets with
    echoes weighted as 1 cm and the first echo alone. Seed 11: the odometry scale bias, which
    only the echoes observe, came out −5.5 % for a true −3.3 %, stretching trajectory and
    plate (ATE 2.34 cm, corners 3.32 cm); the echo std is 3 mm now. Seed 16: a rotation of
    trajectory and plate about the start of 0.7°, which one edge distance per pose observes
    only through the odometry (corners 2.3 cm); the second echo pins both coordinates."""
    cfg = Config().replace(**{"backend.kind": "factor-graph", "seed": seed, **TRACED})
    fg = run_exploration(cfg).to_json()
    # measured: seed 11 ATE 0.46 cm, corners 0.81 cm; seed 16 ATE 0.78 cm, corners 1.48 cm
    assert fg["ate_rmse_m"] <= 0.01
    assert fg["max_corner_error_m"] <= 0.018
    assert fg["max_corner_error_aligned_m"] <= 0.004   # 0.21 / 0.05 cm
    assert fg["coverage"] >= 0.9 and fg["min_edge_distance_m"] >= 0.1
    if seed == 16:  # with the first echo alone it is rotated again: corners 2.25 cm
        alone = run_exploration(cfg.replace(**{"backend.further_echoes": False})).to_json()
        assert alone["max_corner_error_m"] > fg["max_corner_error_m"] + 0.005


def test_the_reported_plate_is_mapped_at_the_final_smoothed_poses():
    # seed 8 of slam_accuracy: during the run the maps follow the smoothed trajectory only
    # when a sensor position moved by > backend.rebuild_tolerance (3 cm), so at the end they
    # were built at poses up to 1.9 cm from the final ones (corner error 3.70 cm scored;
    # 1.6 mm after this 3 m run)
    cfg = Config().replace(**{"backend.kind": "factor-graph", "seed": 8,
                              "explorer.max_distance": 3.0})
    seen = {}

    def after_each_measurement(state):  # the poses the maps were built at, before `finish`
        seen["stale"] = np.array(run.session.map_poses)
        seen["steps"] = state.step

    run = build(cfg, observer=after_each_measurement)
    result = result_of(run, run.explorer.run())
    assert seen["steps"] == result.steps                   # the last measurement's poses
    offset = run.world.robot.sensor_offset
    stale = sensor_position(seen["stale"], offset)
    final = sensor_position(run.session.poses(), offset)
    assert stale.shape == final.shape
    assert np.hypot(*(final - stale).T).max() > 0.001      # the maps were behind the poses
    np.testing.assert_array_equal(np.array(run.session.map_poses), run.session.poses())
    fresh = PlateMapper(cfg, run.world.spec, grid=cfg.explorer.grid)
    fresh.rebuild(final, list(run.maps.mapper.observations))
    np.testing.assert_allclose(result.plate_estimate.corners, fresh.estimate().plate.corners,
                               atol=1e-9)


def test_a_rebuild_replays_the_gate_and_takes_retracted_echoes_out_of_the_maps():
    """A too-long first echo that passed the gate and that a later echo retracted from the
    clearance hull must leave the occupancy grid too: its free disk beyond the edge pushed
    the rectangle's edge out past it (slam_accuracy --outliers 0.1, seed 1: 86 cm corner
    error). A dropped echo stays dropped at the rebuild, and the disks are re-placed at the
    smoothed positions."""
    cfg = Config().replace(**{**SMALL, "backend.kind": "factor-graph",
                              "explorer.max_distance": 0.3})
    run = build(cfg)
    run.explorer.run()
    maps, mapper = run.maps, run.maps.mapper
    r = np.linspace(0.005, 2.0, 400)
    xy, k = run.localizer.sensor_xy.copy(), run.session.index
    assert k == len(run.session.fed) - 1 >= 0
    true = run.world.true_distance()

    def offer(echo):
        obs = EchoObservation(r, np.zeros_like(r), np.zeros_like(r), echo)
        return maps.add(xy, obs, k)

    long = offer(true + 0.028)                 # within the 3 cm gate: passes, mapped
    assert long.mapped == pytest.approx(true + 0.028)
    assert offer(true + 1.0).dropped           # far too long: dropped
    # 2 cm short, within the gate: shows the first one too long by > 2 · echo_tolerance
    assert offer(true - 0.02).retracted == 1
    too_long, dropped = mapper.count - 3, mapper.count - 2
    assert maps.stale and mapper.observations[too_long].first_echo is not None
    poses = run.session.poses()
    assert run.session.rebuild(poses)
    assert mapper.observations[too_long].first_echo is None
    assert mapper.observations[dropped].first_echo is None
    assert mapper.observations[-1].first_echo == pytest.approx(true - 0.02)
    assert too_long in maps.clearance.retracted_tags and not maps.stale
    at = sensor_position(poses[np.array(maps.pose_index)], run.world.robot.sensor_offset)
    np.testing.assert_allclose(mapper.positions, at, atol=1e-12)


def test_too_short_outliers_that_veto_as_a_minority_lose_their_votes():
    """slam_accuracy --outliers 0.1, seed 14: two too-short outliers (0.21 m for 0.35 m, 0.155
    m for 0.374 m), both mapped, then dropped every true echo after them, 2 of the 6 nearest
    mapped echoes against 4, until 10 rejections in a row stopped the run at 23 % coverage.
    After three such drops both lose their votes, and leave the maps."""
    cfg = Config().replace(**{"backend.kind": "factor-graph", "seed": 14, **TRACED,
                              "explorer.max_distance": 2.5})

    def with_outliers(raw, world):
        raw.pipeline = OutlierPipeline(raw.pipeline, 0.1, np.random.default_rng([14, 0x0071]))
        return raw

    run = build(cfg, wrap=with_outliers)
    result = result_of(run, run.explorer.run())
    assert run.explorer.sensor.pipeline.replaced > 0        # the outliers were injected
    assert result.stopped_because == "max_distance" and result.coverage[-1] > 0.8
    assert sorted(run.maps.clearance.unvoted_tags) == [64, 69]
    assert all(run.maps.mapper.observations[k].first_echo is None for k in (64, 69))
    assert result.min_edge_distance_m > 0.1


class _Tracker:
    """A tracker that sees the sensor at (x, y) with heading yaw, or has lost it (NaN)."""

    def __init__(self, xy, yaw):
        self.xy, self.yaw = np.asarray(xy, dtype=float), float(yaw)

    def sensor_xy(self):
        return self.xy

    def heading(self):
        return self.yaw


def test_the_slam_localizer_hands_the_backend_a_tracker_fix_every_nth_measurement():
    """backend.tracker_fix_every = N: measurements 0, N, 2N, … (the first at the start)
    carry the tracked robot pose (the sensor's position less its offset along the tracked
    heading); a lost tracker gives none; N = 0 never reads the tracker."""
    from explorer.engine.localizers import SlamLocalizer

    class Session:
        offset = np.array([0.32, 0.0])

        def __init__(self):
            self.fed, self.index = [], -1

        def current_pose(self):
            return np.zeros(3)

        def sensor_xy(self, pose):
            return sensor_position(pose, self.offset)

        def add(self, u, echoes, ext=None):
            self.fed.append(ext)
            self.index += 1
            return np.zeros(3)

    class Odometry:
        def increment(self):
            return np.zeros(3)

    class Mapper:
        def within_reach(self, xy):
            return True

    yaw = np.pi / 2
    session = Session()
    loc = SlamLocalizer(session, Odometry(), Mapper(), False, _Tracker([1.0, 0.5], yaw), 3)
    for _ in range(7):
        loc.locate(None, 0.0)
    fixes = [k for k, ext in enumerate(session.fed) if ext is not None]
    assert fixes == [0, 3, 6] and loc.fixes == 3
    np.testing.assert_allclose(session.fed[3], [1.0, 0.5 - 0.32, yaw], atol=1e-12)
    lost = SlamLocalizer(Session(), Odometry(), Mapper(), False,
                         _Tracker([np.nan, np.nan], yaw), 1)
    lost.locate(None, 0.0)
    assert lost.session.fed == [None] and lost.fixes == 0
    never = SlamLocalizer(Session(), Odometry(), Mapper(), False, None, 0)
    never.locate(None, 0.0)
    assert never.session.fed == [None]
