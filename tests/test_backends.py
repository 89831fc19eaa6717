"""Ground-truth and dead-reckoning backends, the factory and the odometry noise model."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from ugw_slam.core.config import BackendConfig, Config
from ugw_slam.core.errors import ConfigError, GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.core.se2 import between, compose
from ugw_slam.estimation import BACKENDS, PoseBackend, make_backend
from ugw_slam.estimation.base import odometry_sigmas, sensor_positions
from ugw_slam.estimation.echo_model import associate


def test_ground_truth_uses_external_poses_and_bridges_gaps() -> None:
    gt = make_backend(Config(), (0.0, 0.0, 0.0), "ground-truth")
    gt.add((0.1, 0.0, 0.0), 0.3, external_pose=(1.0, 2.0, 0.5))
    gt.add((0.1, 0.0, 0.0), None)  # tracker lost: chain the odometry
    gt.add((0.1, 0.0, 0.0), None, external_pose=(np.nan, np.nan, np.nan))
    expected = [[1.0, 2.0, 0.5], compose((1.0, 2.0, 0.5), (0.1, 0, 0))]
    expected.append(compose(expected[1], (0.1, 0, 0)))
    np.testing.assert_allclose(gt.poses(), expected, atol=1e-12)
    np.testing.assert_allclose(sensor_positions(gt, (0.32, 0.0))[0],
                               [1.0 + 0.32 * math.cos(0.5), 2.0 + 0.32 * math.sin(0.5)])


def test_dead_reckoning_ignores_echoes_and_tags() -> None:
    dr = make_backend(Config(), (0.2, 0.2, math.pi / 2), "dead-reckoning")
    for _ in range(4):
        dr.add((0.25, 0.0, math.pi / 2), 0.1, external_pose=(9.0, 9.0, 0.0))
    np.testing.assert_allclose(dr.current_pose()[:2], [0.2, 0.2], atol=1e-12)  # a closed square
    assert dr.plate() is None
    dr.initialize_plate(Plate.rectangle(1.7, 1.0))
    assert dr.plate().area == pytest.approx(1.7)


def test_factory_and_protocol() -> None:
    for kind in BACKENDS:
        b = make_backend(Config(), (0.0, 0.0, 0.0), kind)
        assert isinstance(b, PoseBackend) and b.name == kind
        np.testing.assert_allclose(b.current_pose(), [0, 0, 0])
    with pytest.raises(ConfigError, match="backend.kind"):
        make_backend(Config(), kind="slam")


def test_core_imports_without_gtsam() -> None:
    import subprocess
    code = ("import sys; sys.modules['gtsam'] = None; import ugw_slam.estimation as b; "
            "from ugw_slam.core.config import Config; b.make_backend(Config(), kind='ekf'); "
            "import ugw_slam.evaluation.trajectory, ugw_slam.simulation.drive")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_odometry_sigmas_and_between() -> None:
    cfg = BackendConfig()
    s = odometry_sigmas(np.array([0.3, 0.4, 0.0]), cfg)
    np.testing.assert_allclose(s, [0.025, 0.025, math.radians(1.0)])
    turn = odometry_sigmas(np.array([0.0, 0.0, 0.5]), cfg)
    np.testing.assert_allclose(turn, [1e-4, 1e-4, 0.005])
    a, b = np.array([0.3, -0.2, 2.9]), np.array([0.5, 0.1, -3.0])
    np.testing.assert_allclose(compose(a, between(a, b)), b, atol=1e-12)


def test_association_nearest_edge_and_gate() -> None:
    m = np.array([0.0, 1.7, 1.0, 0.0, 0.0])  # axis-aligned 1.7 × 1.0 at the origin
    s = (0.2, 0.5)  # 0.2 from the left edge (k = 2), 0.5 from bottom/top
    assert associate(s, m, np.array([0.21]), 0.15, False) == [(2, 0.21)]
    assert associate(s, m, np.array([0.6]), 0.15, False) == []
    assert associate(s, m, np.array([0.2, 0.49, 1.5]), 0.15, True) == [(2, 0.2), (1, 0.49),
                                                                       (0, 1.5)]
    # a further echo 3 cm off every edge (a second-order ghost) passes the 15 cm gate, not a
    # 2 cm further-echo gate; the first echo is not held to it
    assert associate(s, m, np.array([0.23, 0.53]), 0.15, True) == [(2, 0.23), (1, 0.53)]
    assert associate(s, m, np.array([0.23, 0.53]), 0.15, True,
                     further_gate=0.02) == [(2, 0.23)]
    with pytest.raises(GeometryError, match="initial_pose"):
        make_backend(Config(), (0.0, 0.0), "dead-reckoning")


def test_association_of_a_missed_nearest_echo() -> None:
    """Sensor on the mid-line: bottom and top are 0.5 m away and their echoes can cancel, so
    the detector reports the left edge (1.2 m, assumed sensor at x = 1.2). With a wide gate
    on the nearest edge the echo would drag it 0.7 m out; `missed_gate` gives it to the edge
    that explains it. An echo shorter than the prediction stays with the nearest edge."""
    m = np.array([0.0, 1.7, 1.0, 0.0, 0.0])
    s = (1.2, 0.49)  # nearest: bottom (k = 3, 0.49), then top (0.51), right 0.5, left 1.2
    gates = np.array([0.15, 1.65, 0.15, 1.65])
    assert associate(s, m, np.array([1.19]), gates, False) == [(3, 1.19)]
    assert associate(s, m, np.array([1.19]), gates, False, 0.05) == [(2, 1.19)]
    assert associate(s, m, np.array([0.2]), gates, False, 0.05) == [(3, 0.2)]
    # nothing explains it within missed_gate: the nearest edge's gate decides
    assert associate(s, m, np.array([0.9]), gates, False, 0.05) == [(3, 0.9)]
    assert associate(s, m, np.array([0.9]), 0.15, False, 0.05) == []


def test_plate_stability_gate() -> None:
    from ugw_slam.estimation.base import PlateStability
    gate = PlateStability.from_config(BackendConfig(plate_stable_tolerance=0.01,
                                                    plate_stable_count=3))
    seq = [None] + [Plate.rectangle(1.7 + d, 1.0) for d in (0.3, 0.1, 0.105, 0.11, 0.0, 0.001,
                                                           0.002, 0.003)]
    assert [gate.update(p) for p in seq] == [False] * 6 + [False, False, True]
    with pytest.raises(GeometryError, match="stability"):
        PlateStability(0.0, 3)
