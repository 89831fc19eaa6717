"""Exploration in SLAM mode: drifting wheel odometry, no tracker, the pose backend corrects."""

import json

import numpy as np
import pytest

from explorer.cli.main import main
from explorer.loop import run_exploration
from explorer.robot import WheelOdometry
from ugw_slam.backends.trajectory import read_tum
from ugw_slam.config import BackendConfig, Config

#: a small plate so that a whole exploration takes a few seconds (as in test_loop.py)
SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3, "mapping.grid_margin": 0.8, "seed": 2}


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


#: settings that fix the two worst runs of the default plate (issue 6): echo factors weighted
#: as 3 mm instead of the default 1 cm, maps rebuilt when a smoothed sensor position moved by
#: more than 1 cm instead of 3 cm. Not the defaults: with 10 % outlier echoes they came out
#: slightly worse on the 20-run means, and the EKF (same echo std) less safe
FIXED = {"backend.echo_range_sigma": 0.003, "backend.rebuild_tolerance": 0.01}


@pytest.mark.parametrize("seed", [11, 6])
def test_worst_runs_of_the_default_plate_with_accurate_echo_weights(seed):
    """The two worst runs of `slam_accuracy.py --runs 20 --seed 0` with the defaults.
    Seed 11: with echoes weighted as 1 cm (the pursuit detector's first echo is good to
    ~0.3 mm) the odometry scale bias came out −5.5 % for a true −3.3 %, stretching trajectory
    and plate: ATE 2.34 cm, corners 3.32 cm. Seed 6 (corners 2.54 cm; 3.22 cm with the 3 mm
    std alone): the scored rectangle came from maps built at poses up to 1.9 cm from the
    final smoothed ones, below the 3 cm rebuild tolerance (1.60 cm rebuilt at the final
    poses)."""
    cfg = Config().replace(**{"backend.kind": "factor-graph", "seed": seed, **FIXED})
    fg = run_exploration(cfg).to_json()
    # measured: seed 11 ATE 0.85 cm, corners 1.37 cm; seed 6 ATE 0.68 cm, corners 1.39 cm
    assert fg["ate_rmse_m"] <= 0.012
    assert fg["max_corner_error_m"] <= 0.018
    assert fg["max_corner_error_aligned_m"] <= 0.006   # 0.34 / 0.22 cm (defaults: 0.81 / 1.08)
    assert fg["coverage"] >= 0.9 and fg["min_edge_distance_m"] >= 0.1


def test_the_reported_plate_is_mapped_at_the_final_smoothed_poses():
    # seed 8 of slam_accuracy: during the run the maps follow the smoothed trajectory only
    # when a sensor position moved by > backend.rebuild_tolerance (3 cm), so at the end they
    # were built at poses up to 1.9 cm from the final ones (corner error 3.70 cm scored;
    # 1.6 mm after this 3 m run)
    from explorer.loop import ExplorationRun
    from ugw_slam.geometry import sensor_position
    from ugw_slam.mapping.mapper import PlateMapper

    cfg = Config().replace(**{"backend.kind": "factor-graph", "seed": 8,
                              "explorer.max_distance": 3.0})
    run = ExplorationRun(cfg, None, None)
    result = run.run(False)
    stale = sensor_position(np.array(run._map_poses), run.robot.sensor_offset)
    final = sensor_position(run.backend.poses(), run.robot.sensor_offset)
    assert np.hypot(*(final - stale).T).max() > 0.001      # the maps were behind the poses
    fresh = PlateMapper(cfg, run.spec, grid=cfg.explorer.grid)
    fresh.rebuild(final, list(run.mapper.observations))
    np.testing.assert_allclose(result.plate_estimate.corners, fresh.estimate().plate.corners,
                               atol=1e-9)
