"""`ugw process` of datasets simulated along explore paths: the SLAM session of the loop.

Three explorations of the default plate are recorded as datasets (tracker noise, drifting
odometry) and processed offline with the factor graph and the EKF; the plate they estimate
must lie within 1.5 cm of the true one at every corner (before the loop and `ugw process`
shared one SLAM session, the offline backends were 18–24 cm off on such paths).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config
from ugw_slam.offline import process_dataset
from ugw_slam.simulation.dataset import simulate_dataset

SEEDS = (0, 1, 2)
#: the exploration is cut at this path length: most of the plate is mapped by then
CAP = {"explorer.max_distance": 3.0}


@pytest.fixture(scope="module")
def explore_datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("explore")
    paths = {}
    for seed in SEEDS:
        cfg = Config().replace(seed=seed, **CAP)
        result = out / f"explore{seed}.json"
        result.write_text(json.dumps(run_exploration(cfg).to_json()))
        paths[seed] = out / f"explore{seed}.h5"
        simulate_dataset(cfg, paths[seed], path="explore", explore_result=result)
    return paths


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["factor-graph", "ekf"])
@pytest.mark.parametrize("seed", SEEDS)
def test_slam_backends_estimate_the_plate_within_1p5_cm(
        explore_datasets: dict[int, Path], seed: int, backend: str) -> None:
    result = process_dataset(explore_datasets[seed], Config().replace(seed=seed),
                             backend=backend)
    assert result.plate_true is not None and result.corner_error is not None
    assert result.corner_error <= 0.015
    # the maps are those of the final smoothed poses: every measurement is mapped once
    assert result.mapper.count == len(result.rows)
