"""Factor-graph backend on a synthetic drive inside the known 1.7 × 1.0 m plate.

Odometry drifts with zero-mean errors of 5 % of each increment's length (translation) and
2°/m (yaw); the first echo is the true sensor-to-nearest-edge distance + N(0, (3 mm)²).
The landmark is initialised after 50 measurements from the true rectangle perturbed by
(+1°, +2, −3, +3, −2 cm), standing in for the beamforming estimate.
ATE and corner errors are after the SE(2) alignment of the trajectory (trajectory.py);
the unaligned ATE is asserted too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ugw_slam.core.config import BackendConfig
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.estimation.dead_reckoning import DeadReckoningBackend
from ugw_slam.estimation.echo_model import rectangle_params, rectangle_plate
from ugw_slam.estimation.factor_graph import FactorGraphBackend
from ugw_slam.evaluation.trajectory import slam_errors
from ugw_slam.simulation.drive import SyntheticDrive, loop_drive, replay

OFFSET = (0.32, 0.0)
CFG = BackendConfig(echo_range_sigma=0.004)
INIT_AFTER = 50
PERTURB = np.array([np.deg2rad(1.0), 0.02, -0.03, 0.03, -0.02])


def run(backend: FactorGraphBackend | DeadReckoningBackend, plate: Plate,
        drive: SyntheticDrive, tags_every: int = 0) -> None:
    initial = rectangle_plate(rectangle_params(plate) + PERTURB)
    replay(backend, drive, initial, INIT_AFTER, tags_every)


def errors(backend: FactorGraphBackend | DeadReckoningBackend, plate: Plate,
           drive: SyntheticDrive) -> dict[str, float]:
    e = slam_errors(backend.poses(), drive.poses, backend.plate(), plate)
    return {"ate": e["ate_m"], "ate_raw": e["ate_raw_m"], "corner": e["corner_m"],
            "corner_raw": e["corner_raw_m"]}


@pytest.fixture(scope="module", params=[0, 1, 2])
def scenario(request: pytest.FixtureRequest) -> tuple[Plate, SyntheticDrive, dict, dict]:
    plate, drive = loop_drive(CFG, np.random.default_rng(request.param))
    fg = FactorGraphBackend(CFG, OFFSET, drive.start)
    dr = DeadReckoningBackend(drive.start)
    run(fg, plate, drive)
    run(dr, plate, drive)
    return plate, drive, errors(fg, plate, drive), errors(dr, plate, drive)


def test_factor_graph_beats_dead_reckoning(scenario) -> None:
    _, drive, fg, dr = scenario
    assert drive.distance > 7.0 and len(drive.poses) > 500
    # seeds 0/1/2: ATE 3.4/3.4/3.0 mm (unaligned 5.6/5.5/10.8) vs dead reckoning
    # 8.2/12.8/13.3 mm (9.3/25.9/21.6); corners 2.7/1.8/4.9 mm (initial rectangle: 60 mm)
    assert fg["ate"] <= 0.02 and fg["ate_raw"] <= 0.02
    assert fg["ate"] < dr["ate"] / 2 and fg["ate_raw"] < dr["ate_raw"]
    assert fg["corner"] <= 0.02
    # unaligned, the corners also carry the global-heading gauge error, which only the
    # odometry from the anchored start fixes: 14.6/12.1/27.7 mm. This drive's odometry has
    # zero-mean errors only, so the bias variable (backend.odometry_bias) is a free extra
    # heading drift here (17.7 mm for seed 2 without it); the explorer's odometry is biased
    assert fg["corner_raw"] <= 0.03


@pytest.mark.parametrize("gate", [0.15, 10.0])
def test_robust_noise_meets_targets_with_ten_percent_outliers(gate: float) -> None:
    cfg = dataclasses.replace(CFG, echo_gate=gate)
    plate, drive = loop_drive(cfg, np.random.default_rng(3), outlier_rate=0.1)
    assert 0.07 < drive.outlier.mean() < 0.13
    fg = FactorGraphBackend(cfg, OFFSET, drive.start)
    run(fg, plate, drive)
    e = errors(fg, plate, drive)
    # gate 0.15 m: ATE 3.9 mm (12.2 unaligned), corner 5.8 mm; no gate: 3.8 (11.9), 5.8 mm
    assert e["ate"] <= 0.02 and e["ate_raw"] <= 0.02 and e["corner"] <= 0.02
    if gate == 0.15:  # 32 of 68 outliers fall outside the gate; the Cauchy kernel and the
        # missed-echo association (echo_model.associate) take care of the others
        assert fg.echoes_rejected >= 0.4 * drive.outlier.sum()


def test_without_robust_noise_ungated_outliers_break_the_estimate() -> None:
    # without the bias variable: with it, metre-sized residuals drive the scale bias to −1
    # and gtsam reports an indeterminate system instead of a bad estimate
    cfg = dataclasses.replace(CFG, echo_gate=10.0, odometry_bias=False)
    plate, drive = loop_drive(cfg, np.random.default_rng(3), outlier_rate=0.1, loops=2)
    fg = FactorGraphBackend(cfg, OFFSET, drive.start, robust=False)
    run(fg, plate, drive)
    assert errors(fg, plate, drive)["ate"] > 0.05  # 96 mm


def test_systematic_odometry_bias_is_estimated() -> None:
    """+3 % scale and +2°/m yaw bias on top of the random errors: the bias variable
    (odometry_model) estimates both and removes most of the world-frame error."""
    plate, drive = loop_drive(CFG, np.random.default_rng(0), scale_bias=0.03,
                              yaw_bias_deg_per_m=2.0)
    fg = FactorGraphBackend(CFG, OFFSET, drive.start)
    plain = FactorGraphBackend(dataclasses.replace(CFG, odometry_bias=False), OFFSET,
                               drive.start)
    dr = DeadReckoningBackend(drive.start)
    for backend in (fg, plain, dr):
        run(backend, plate, drive)
    e, p, d = (errors(b, plate, drive) for b in (fg, plain, dr))
    # estimated (0.0277, 1.77°/m) for (0.03, 2°/m); the prior std is (0.05, 2°/m)
    np.testing.assert_allclose(fg.odometry_bias(), [0.03, np.deg2rad(2.0)], atol=0.006)
    assert e["ate"] <= 0.005 and e["ate_raw"] <= 0.01  # 3.1 and 5.4 mm
    assert e["corner"] <= 0.005 and e["corner_raw"] <= 0.02  # 2.5 and 14.1 mm
    # without the bias variable: ATE 7.2 (17.5) mm, corners 10.8 (44.8) mm
    assert p["ate_raw"] > 2 * e["ate_raw"] and p["corner_raw"] > 2 * e["corner_raw"]
    assert d["ate"] > 2 * e["ate"] and d["ate_raw"] > 2 * e["ate_raw"]  # 24.8 and 50.7 mm
    assert plain.odometry_bias() is None


def test_ar_tag_priors_fix_the_global_frame() -> None:
    plate, drive = loop_drive(CFG, np.random.default_rng(0))
    fg = FactorGraphBackend(CFG, OFFSET, drive.start)
    run(fg, plate, drive, tags_every=40)
    e = errors(fg, plate, drive)
    assert e["ate_raw"] <= 0.006 and e["corner_raw"] <= 0.01  # 3.0 and 4.2 mm


def test_bookkeeping_and_pending_echoes() -> None:
    plate, drive = loop_drive(CFG, np.random.default_rng(0), loops=1)
    fg = FactorGraphBackend(CFG, OFFSET, drive.start)
    np.testing.assert_allclose(fg.current_pose(), drive.start)
    assert fg.poses().shape == (0, 3) and fg.plate() is None
    for u, d in zip(drive.odometry[:20], drive.echoes[:20], strict=True):
        fg.add(u, d)
    assert fg.poses().shape == (20, 3) and fg.echoes_used == 0
    np.testing.assert_allclose(fg.current_pose(), fg.poses()[-1], atol=1e-12)
    fg.initialize_plate(plate)
    assert fg.echoes_used == 20  # the stored echoes are attached at initialisation
    before = rectangle_params(fg.plate())
    fg.initialize_plate(Plate.rectangle(1.0, 1.0))  # later estimates are ignored
    np.testing.assert_allclose(rectangle_params(fg.plate()), before)
    fg.add((0.02, 0.0, 0.0), None)
    fg.add((0.02, 0.0, 0.0), [0.3, 0.7], external_pose=[np.nan, np.nan, np.nan])
    assert fg.poses().shape == (22, 3)


@pytest.mark.parametrize(("args", "match"), [
    (((0.1, 0.0), 0.2), "odometry_increment"),
    (((0.1, 0.0, np.nan), 0.2), "odometry_increment"),
    (((0.1, 0.0, 0.0), -0.2), "echo_m"),
    (((0.1, 0.0, 0.0), 0.2, (1.0, 2.0)), "external_pose"),
])
def test_bad_measurements_raise(args: tuple, match: str) -> None:
    fg = FactorGraphBackend(CFG, OFFSET)
    with pytest.raises(GeometryError, match=match):
        fg.add(*args)


def test_further_echoes_are_gated_and_associated() -> None:
    """Second echo = distance to the second-nearest edge (+3 mm noise) on every measurement."""
    cfg = dataclasses.replace(CFG, further_echoes=True)
    rng = np.random.default_rng(4)
    plate, drive = loop_drive(cfg, rng, loops=2)
    second = np.sort(plate.edge_distances(sensor_position(drive.poses, OFFSET)), axis=1)[:, 1]
    second = second + rng.normal(0.0, 0.003, len(second))
    fg = FactorGraphBackend(cfg, OFFSET, drive.start)
    initial = rectangle_plate(rectangle_params(plate) + PERTURB)
    for i, (u, d1, d2) in enumerate(zip(drive.odometry, drive.echoes, second, strict=True)):
        fg.add(u, [d1, d2])
        if i == INIT_AFTER:
            fg.initialize_plate(initial)
    n = len(drive.poses)
    assert fg.echoes_used >= 1.9 * n  # 520 of 520
    e = errors(fg, plate, drive)
    assert e["ate"] <= 0.02 and e["corner"] <= 0.02  # 2.4 and 1.2 mm


@pytest.mark.parametrize("perturb", [
    (1.0, 0.02, -0.15, 0.30, -0.02),  # unexplored top 15 cm in, left 30 cm out: 5.2, 5.9 mm
    (1.0, 0.02, 0.30, -0.15, -0.02),  # top 30 cm out, left 15 cm in: ATE 7.0, corner 9.5 mm
])
def test_unexplored_edges_of_the_initial_rectangle_are_corrected(perturb: tuple) -> None:
    """At initialisation only the bottom and right edges have echoes; the two unexplored
    edges get the weak prior and a wide gate, so later echoes pull them into place (10 %
    outliers). This is the wide-gate mechanism alone (Huber, no missed-echo association, no
    bias variable). With the defaults an edge placed 15 cm too close is not pulled out
    (an echo that much longer than its prediction is given to another edge that explains it,
    echo_model.associate) and the Cauchy kernel hardly pulls an edge 30 cm in: corner
    errors 28 and 33 cm on this drive; in the explorer the re-seeding from the beamforming
    rectangle (ugw_slam/estimation/session.py `SlamSession._needs_reseed`) handles such a
    wrong seed."""
    cfg = dataclasses.replace(CFG, robust_kernel="huber", missed_echo_gate=10.0,
                              odometry_bias=False)
    plate, drive = loop_drive(cfg, np.random.default_rng(0), outlier_rate=0.1)
    m = rectangle_params(plate) + np.array([np.deg2rad(perturb[0]), *perturb[1:]])
    fg = FactorGraphBackend(cfg, OFFSET, drive.start)
    replay(fg, drive, rectangle_plate(m), INIT_AFTER)
    e = errors(fg, plate, drive)
    assert e["ate"] <= 0.01 and e["ate_raw"] <= 0.02 and e["corner"] <= 0.015
    if perturb[2] > 0:  # with a tight prior on all edges the outward-placed one is stuck
        stiff = FactorGraphBackend(dataclasses.replace(cfg, unseen_edge_sigma=0.05), OFFSET,
                                   drive.start)
        replay(stiff, drive, rectangle_plate(m), INIT_AFTER)
        assert errors(stiff, plate, drive)["ate"] > 0.02  # 35 mm


def test_initialize_before_any_measurement() -> None:
    fg = FactorGraphBackend(CFG, OFFSET, (0.2, 0.2, 0.0))
    fg.initialize_plate(Plate.rectangle(1.7, 1.0))
    fg.add((0.02, 0.0, 0.0), 0.2)  # sensor at (0.54, 0.2): 0.2 m from the bottom edge
    fg.add((0.02, 0.0, 0.0), 0.2)
    assert fg.echoes_used == 2
    np.testing.assert_allclose(fg.poses()[:, :2], [[0.22, 0.2], [0.24, 0.2]], atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_echoes_distance_scale_is_estimated_through_the_sensor_offset(seed: int) -> None:
    """Waves 10 % slower than the model (every echo 1/0.9 of the true distance) and +4 %
    odometry scale: the turns in place swing the sensor, 32 cm from the rotation centre, by a
    length the wheels do not scale, so κ (echo_scale_sigma) separates from the odometry
    bias. Seeds 0/1/2: κ̂ 0.892/0.895/0.896 ± 0.005, ATE 5.3/3.6/5.0 mm, corners
    7.1/3.5/8.2 mm; without κ 34–36 mm and 86–94 mm. Without the offset nothing fixes the
    length scale but the odometry's prior: σ_κ stays 0.057–0.064."""
    plate, drive = loop_drive(CFG, np.random.default_rng(seed), scale_bias=0.04,
                              echo_scale=0.9)
    fg = FactorGraphBackend(CFG, OFFSET, drive.start, echo_scale_sigma=0.15)
    plain = FactorGraphBackend(CFG, OFFSET, drive.start)
    for backend in (fg, plain):
        run(backend, plate, drive)
    kappa, sigma = fg.echo_scale()
    assert kappa == pytest.approx(0.9, abs=0.015) and sigma <= 0.01
    e, p = errors(fg, plate, drive), errors(plain, plate, drive)
    assert e["ate"] <= 0.01 and e["corner"] <= 0.015
    assert p["ate"] > 0.025 and p["corner"] > 0.05
    assert plain.echo_scale() is None

    _, still = loop_drive(CFG, np.random.default_rng(seed), offset=(0.0, 0.0),
                          scale_bias=0.04, echo_scale=0.9)
    particle = FactorGraphBackend(CFG, (0.0, 0.0), still.start, echo_scale_sigma=0.15)
    run(particle, plate, still)
    assert particle.echo_scale()[1] >= 0.04
