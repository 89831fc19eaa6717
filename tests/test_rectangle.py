"""Rectangle estimate (eq. 3.5): exact decoupled maximiser, sensor constraint, refinement,
any rotation/offset; and the same on the real simulator on a short lawn-mower path."""

from __future__ import annotations

import numpy as np
import pytest
from mapping_synth import R_GRID, lawnmower_world, synthetic_observation

from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import PlateMapper, first_layout
from ugw_slam.mapping.masks import support_function
from ugw_slam.mapping.rectangle import estimate_rectangle, rectangle_errors
from ugw_slam.sensing.observation import EchoObservation


def synthetic_run(w: float, h: float, angle: float, origin: tuple[float, float],
                  seed: int = 0) -> tuple[BeamformingMap, np.ndarray, Plate]:
    rng = np.random.default_rng(seed)
    plate = Plate.rectangle(w, h, np.deg2rad(angle), origin)
    pts = lawnmower_world(w, h, angle, origin, step=0.15, lane=0.2)
    spec = GridSpec.around(pts[0], 2.2, 0.01)
    bmap = BeamformingMap.for_grid(spec, theta_step=np.deg2rad(0.5), r_step=0.005,
                                   max_range=2.0)
    for p in pts:
        obs = synthetic_observation(plate, p, rng)
        bmap.add(p, obs.r_grid, obs.envelope)
    return bmap, pts, plate


@pytest.mark.parametrize("angle", [0.0, 12.0, 37.3, 89.8, -20.0, 135.0])
def test_recovers_plate_at_any_rotation_and_offset(angle: float) -> None:
    bmap, pts, plate = synthetic_run(1.2, 0.8, angle, (0.35, -0.2))
    est = estimate_rectangle(bmap, support_function(pts, bmap.normals))
    assert est is not None
    err, ang = rectangle_errors(est, plate)
    assert err <= 0.005, (angle, err)
    assert ang <= 0.1, (angle, ang)
    assert 0.0 <= est.theta0 < np.pi / 2
    assert est.score > 0


def test_subgrid_refinement_beats_the_half_step() -> None:
    # 12.25° lies halfway between two 0.5° rows: without refinement the error is 0.25°
    bmap, pts, plate = synthetic_run(1.0, 0.9, 12.25, (-0.1, 0.2), seed=1)
    est = estimate_rectangle(bmap, support_function(pts, bmap.normals))
    err, ang = rectangle_errors(est, plate)
    assert ang < 0.1
    assert err < 0.004


def test_every_sensor_stays_inside_despite_strong_short_echoes() -> None:
    # every envelope has a huge spurious peak 3 cm from the sensor: the unconstrained optimum
    # would put the edges through the path; the constraint keeps all sensors inside
    rng = np.random.default_rng(2)
    plate = Plate.rectangle(1.0, 0.7, 0.3, (0.1, 0.1))
    pts = lawnmower_world(1.0, 0.7, np.rad2deg(0.3), (0.1, 0.1), step=0.1, lane=0.15)
    bmap = BeamformingMap.for_grid(GridSpec.around(pts[0], 2.0, 0.01),
                                   theta_step=np.deg2rad(0.5), r_step=0.005, max_range=2.0)
    for p in pts:
        obs = synthetic_observation(plate, p, rng)
        env = obs.envelope + 5.0 * np.exp(-0.5 * ((R_GRID - 0.03) / 0.01) ** 2)
        bmap.add(p, R_GRID, env)
    free = estimate_rectangle(bmap)
    assert free is not None and not np.all(free.plate.contains(pts))
    est = estimate_rectangle(bmap, support_function(pts, bmap.normals))
    assert np.all(est.plate.contains(pts, margin=-1e-9))


def test_decoupled_maximiser_is_the_exact_grid_optimum() -> None:
    # brute force over θ0 rows: the chosen θ0 row has the largest sum of the four row maxima
    bmap, pts, _ = synthetic_run(0.9, 0.6, 25.0, (0.0, 0.0), seed=3)
    lower = support_function(pts, bmap.normals)
    est = estimate_rectangle(bmap, lower)
    v = np.where(bmap.line_r() >= lower[:, None] - 1e-9, bmap.values, -np.inf)
    rowmax = v.max(axis=1)
    q = bmap.n_theta // 4
    sums = np.array([rowmax[[k, k + q, k + 2 * q, k + 3 * q]].sum() for k in range(q)])
    k_best = int(np.argmax(sums))
    dtheta = 2 * np.pi / bmap.n_theta
    gap = np.mod(est.theta0 - k_best * dtheta + np.pi / 4, np.pi / 2) - np.pi / 4
    assert abs(gap) <= dtheta / 2 + 1e-12
    assert np.isclose(est.score * bmap.count, sums[k_best], rtol=1e-5)


def test_none_before_the_first_measurement() -> None:
    bmap = BeamformingMap((0.0, 0.0), 1.0, theta_step=np.deg2rad(1.0), r_step=0.01,
                          max_range=1.0)
    assert estimate_rectangle(bmap) is None
    mapper = PlateMapper(Config(), GridSpec.around((0.0, 0.0), 1.0, 0.01))
    assert mapper.estimate() is None
    flat = EchoObservation(np.arange(0, 1.0, 0.005), np.zeros(200), np.zeros(200), None)
    mapper.update((0.0, 0.0), flat)
    est = mapper.estimate()  # a flat map still gives a valid (degenerate) rectangle
    assert est is not None and est.plate.contains([[0.0, 0.0]], margin=-1e-9)[0]


@pytest.mark.parametrize("spec", ["1.5x2.0:0:0,0", "1.2x0.8:12:0.35,-0.2"])
def test_simulated_short_path_meets_the_accuracy_targets(spec: str) -> None:
    pytest.importorskip("ugw_slam.simulation.simulator")
    pytest.importorskip("ugw_slam.sensing.pipeline")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "mapping_accuracy.py"
    module_spec = importlib.util.spec_from_file_location("mapping_accuracy", path)
    mod = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(mod)
    rec = mod.run_plate(spec, Config(), seed=1, step=0.2, lane=0.2)
    print(rec)
    assert rec["max_corner_error_m"] <= 0.01
    assert rec["angle_error_deg"] <= 0.5


def test_a_side_beyond_the_records_range_has_a_small_vote():
    # the first 1.2 m of a 6 × 1 m plate: the right edge lies past the 2 m records, so its
    # side of M̂ only bounds the known region and gets the noise floor's vote (measured 0.18)
    plate = Plate.rectangle(6.0, 1.0)
    path = np.array([[x, y] for y in (0.3, 0.5, 0.7) for x in np.arange(0.3, 1.21, 0.1)])
    cfg = Config()
    mapper = PlateMapper(cfg, first_layout(path[0], cfg.mapping.cell_size))
    rng = np.random.default_rng(4)
    for p in path:
        mapper.update(p, synthetic_observation(plate, p, rng))
    est = mapper.estimate()
    share = est.votes / est.votes.max()
    right = np.isclose(np.cos(est.theta), 1.0, atol=0.01)
    assert right.sum() == 1
    assert share[right][0] < 0.25 and share[~right].min() > 0.4
