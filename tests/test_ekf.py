"""EKF baseline on the same synthetic drive as the factor graph (see test_factor_graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ugw_slam.core.config import BackendConfig
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.core.se2 import compose
from ugw_slam.estimation.dead_reckoning import DeadReckoningBackend
from ugw_slam.estimation.echo_model import rectangle_params, rectangle_plate
from ugw_slam.estimation.ekf import EKFBackend, pose_residual
from ugw_slam.evaluation.trajectory import slam_errors
from ugw_slam.simulation.drive import loop_drive, replay

OFFSET = (0.32, 0.0)
CFG = BackendConfig(ekf_echo_range_sigma=0.004)
PERTURB = np.array([np.deg2rad(1.0), 0.02, -0.03, 0.03, -0.02])


def _run(seed: int, **kwargs: float) -> tuple[dict, dict, EKFBackend, np.ndarray]:
    tags = int(kwargs.pop("tags_every", 0))
    plate, drive = loop_drive(CFG, np.random.default_rng(seed), **kwargs)
    initial = rectangle_plate(rectangle_params(plate) + PERTURB)
    ekf, dr = EKFBackend(CFG, OFFSET, drive.start), DeadReckoningBackend(drive.start)
    replay(ekf, drive, initial, 50, tags)
    replay(dr, drive, initial, 50, tags)
    return (slam_errors(ekf.poses(), drive.poses, ekf.plate(), plate),
            slam_errors(dr.poses(), drive.poses, None, plate), ekf, drive.outlier)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekf_tracks_the_drive(seed: int) -> None:
    e, dr, ekf, _ = _run(seed)
    # seeds 0/1/2: ATE 6.6/5.2/5.0 mm (dead reckoning 8.2/12.8/13.3), corners 7.2/4.0/4.4 mm
    assert e["ate_m"] <= 0.01 and e["ate_raw_m"] <= 0.015
    assert e["ate_m"] < dr["ate_m"]
    assert e["corner_m"] <= 0.01 and e["corner_raw_m"] <= 0.025
    p = ekf._ekf.P
    assert np.allclose(p, p.T) and np.min(np.linalg.eigvalsh(p)) > 0.0


def test_ekf_gates_ten_percent_outliers() -> None:
    e, _, ekf, outlier = _run(3, outlier_rate=0.1)
    assert e["ate_m"] <= 0.01 and e["corner_m"] <= 0.01  # 4.0 and 3.3 mm
    assert ekf.echoes_rejected >= 0.75 * outlier.sum()  # 57 of 68


def test_ekf_with_tags_fixes_the_global_frame() -> None:
    e, _, _, _ = _run(0, tags_every=40)
    assert e["ate_raw_m"] <= 0.008 and e["corner_raw_m"] <= 0.006  # 5.1 and 3.0 mm


def test_prediction_is_composition_with_consistent_jacobian() -> None:
    ekf = EKFBackend(CFG, OFFSET, (0.3, 0.2, 2.0))
    u = np.array([0.05, 0.01, 0.1])
    x0 = ekf.current_pose()
    ekf.add(u, None)
    np.testing.assert_allclose(ekf.current_pose(), compose(x0, u), atol=1e-12)
    eps, f = 1e-6, ekf._ekf.F
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        num = (compose(x0 + d, u) - compose(x0 - d, u)) / (2 * eps)
        np.testing.assert_allclose(f[:3, j], num, atol=1e-8)
    assert ekf.poses().shape == (1, 3) and ekf.plate() is None
    assert ekf.echoes_used == 0  # echoes before the plate is initialised are dropped


def test_external_pose_update_wraps_the_yaw() -> None:
    np.testing.assert_allclose(pose_residual(np.array([0, 0, -math.pi + 0.01]),
                                             np.array([0, 0, math.pi - 0.01])), [0, 0, 0.02],
                               atol=1e-12)
    ekf = EKFBackend(CFG, OFFSET, (0.0, 0.0, math.radians(179.0)))
    ekf.add((0.0, 0.0, 0.0), None, external_pose=(0.0, 0.0, math.radians(-179.0)))
    yaw = math.degrees(ekf.current_pose()[2])
    assert abs(abs(yaw) - 180.0) < 2.0  # stays near ±180°, not pulled towards 0°


def test_initialize_plate_once_and_bad_input() -> None:
    ekf = EKFBackend(CFG, OFFSET)
    plate = Plate.rectangle(1.7, 1.0)
    ekf.initialize_plate(plate)
    ekf.initialize_plate(Plate.rectangle(1.0, 1.0))
    np.testing.assert_allclose(np.sort(ekf.plate().corners, axis=0),
                               np.sort(plate.corners, axis=0), atol=1e-12)
    with pytest.raises(GeometryError, match="echo_m"):
        ekf.add((0.0, 0.0, 0.0), [0.1, np.inf])
    with pytest.raises(GeometryError, match="sensor_offset"):
        EKFBackend(CFG, (0.1, 0.2, 0.3))
