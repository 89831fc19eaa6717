"""TUM export and trajectory metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ugw_slam.core.errors import DatasetError, GeometryError
from ugw_slam.core.geometry import Plate, rotation
from ugw_slam.evaluation.trajectory import (
    align_se2,
    ate_rmse,
    max_corner_error,
    read_tum,
    slam_errors,
    trajectory_moved,
    transform_plate,
    transform_poses,
    write_tum,
)


def _poses(n: int = 50, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([np.cumsum(rng.normal(0, 0.05, n)), np.cumsum(rng.normal(0, 0.05, n)),
                            rng.uniform(-math.pi, math.pi, n)])


def test_tum_round_trip_and_format(tmp_path: Path) -> None:
    poses, t = _poses(), np.arange(50) * 0.5
    path = tmp_path / "traj.tum"
    write_tum(path, t, poses)
    lines = path.read_text().splitlines()
    assert lines[0] == "# t x y z qx qy qz qw" and len(lines) == 51
    cols = np.array(lines[1].split(), dtype=float)
    yaw = poses[0, 2]
    np.testing.assert_allclose(cols, [0.0, poses[0, 0], poses[0, 1], 0, 0, 0,
                                      math.sin(yaw / 2), math.cos(yaw / 2)], atol=1e-9)
    t2, p2 = read_tum(path)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    np.testing.assert_allclose(p2[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2[:, 2] - poses[:, 2]))), 0.0, atol=1e-8)


def test_tum_bad_input(tmp_path: Path) -> None:
    with pytest.raises(GeometryError, match="times"):
        write_tum(tmp_path / "x.tum", [0.0], _poses(3))
    bad = tmp_path / "bad.tum"
    bad.write_text("1 2 3\n")
    with pytest.raises(DatasetError, match="8 columns"):
        read_tum(bad)
    with pytest.raises(DatasetError, match="not a TUM"):
        read_tum(tmp_path / "missing.tum")


def test_ate_closed_forms() -> None:
    ref = _poses()
    assert ate_rmse(ref, ref) == pytest.approx(0.0, abs=1e-12)
    # a rigid motion of the whole trajectory: aligned ATE 0, unaligned = the shift of each point
    rot, t = rotation(0.3), np.array([0.4, -0.1])
    moved = transform_poses(ref, rot, t)
    assert ate_rmse(moved, ref) == pytest.approx(0.0, abs=1e-9)
    shifted = ref + np.array([0.03, 0.04, 0.0])
    assert ate_rmse(shifted, ref, align=False) == pytest.approx(0.05, abs=1e-12)
    # alternating ±e across a straight line cannot be aligned away: RMSE = e
    line = np.column_stack([np.linspace(0, 1, 100), np.zeros(100), np.zeros(100)])
    wiggle = line + np.column_stack([np.zeros(100), 0.01 * (-1.0) ** np.arange(100), np.zeros(100)])
    assert ate_rmse(wiggle, line) == pytest.approx(0.01, rel=1e-3)  # a 1e-4 rotation helps
    r_est, t_est = align_se2(moved, ref)
    np.testing.assert_allclose(r_est, rotation(0.3).T, atol=1e-9)
    with pytest.raises(GeometryError, match="equal lengths"):
        ate_rmse(ref[:10], ref)


def test_corner_error_and_transform() -> None:
    plate = Plate.rectangle(1.7, 1.0, 0.2, (0.3, -0.2))
    rolled = Plate(np.roll(plate.corners, 1, axis=0))
    assert max_corner_error(rolled, plate) == pytest.approx(0.0, abs=1e-12)
    shifted = transform_plate(plate, np.eye(2), np.array([0.006, 0.008]))
    assert max_corner_error(shifted, plate) == pytest.approx(0.01, abs=1e-12)
    bigger = Plate.rectangle(1.72, 1.0, 0.2, (0.3, -0.2))
    assert max_corner_error(bigger, plate) == pytest.approx(0.02, abs=1e-12)
    e = slam_errors(_poses(), _poses(), None, plate)
    assert e["ate_m"] == pytest.approx(0.0, abs=1e-12) and e["corner_m"] == math.inf


def test_trajectory_moved() -> None:
    p = _poses(20)
    q = np.vstack([p, _poses(5, 1)])
    assert not trajectory_moved(p, q, 0.005)
    q[3, 1] += 0.01
    assert trajectory_moved(p, q, 0.005) and not trajectory_moved(p, q, 0.02)
    assert not trajectory_moved(np.zeros((0, 3)), q, 0.005)
    with pytest.raises(GeometryError, match="fewer"):
        trajectory_moved(q, p, 0.01)
