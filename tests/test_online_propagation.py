"""Online estimation of the propagation model during an exploration (OnlinePropagation).

The maps heard again with the same echoes are the maps; the conservative clearance bound
scales the echoes; the confidence rules refuse what they must; and an exploration on a plate
whose waves are 10 % slower than the stated model ends with the model, the maps and the
plate estimate of the truth."""

from __future__ import annotations

import numpy as np
import pytest

from explorer.sim.run import build, result_of, run_exploration
from ugw_slam.core.config import Config
from ugw_slam.estimation.calibration import a0_group_velocity
from ugw_slam.estimation.online import AGREEMENT, MIN_PATH, RELAX_STEP, OnlinePropagation
from ugw_slam.estimation.session import SCALE_SIGMAS, SCALE_TOLERANCE
from ugw_slam.evaluation.trajectory import max_corner_error
from ugw_slam.physics.propagation import PropagationParams

#: a small plate so that a whole exploration takes a few seconds (as in test_loop.py)
SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3, "seed": 2}
#: the done-means mismatch of the issue: waves 8 % slower, plate 5.2 mm for a stated 6 mm
MISMATCH = {"simulation.velocity_scale": 0.92, "simulation.thickness": 0.0052,
            "propagation.online": True}


def _maps_state(maps):
    m = maps.mapper
    return (m.probability.copy(), m.in_plate.copy(), m.radius.copy(),
            maps.clearance.clearance(np.array(m.positions)).copy())


def test_the_maps_heard_again_with_the_same_echoes_are_the_same_maps():
    """The gate heard again makes the decisions it logged (one echo rejected here)."""
    cfg = Config().replace(**{**SMALL, "explorer.max_distance": 0.6})
    run = build(cfg)
    run.explorer.run()
    maps = run.maps
    assert maps.mapper.count > 20 and maps.start_count == 3
    rejected = maps.rejected
    assert maps.rebuild(np.array(maps.mapper.positions))   # the logged gate, replayed
    before = _maps_state(maps)
    maps.reheard(list(maps.received))                        # the gate itself, again
    assert maps.rejected == rejected
    for a, b in zip(before, _maps_state(maps), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_conservative_bound_takes_the_echoes_times_its_scale_but_the_start():
    cfg = Config().replace(**{**SMALL, "explorer.max_distance": 0.6})
    run = build(cfg)
    run.explorer.run()
    maps = run.maps
    at = np.array(maps.mapper.positions)
    full = maps.clearance.clearance(at)
    k_full = maps.clearance.mask(0.0)
    maps.reheard(list(maps.received), bound_scale=0.85)
    scaled = maps.clearance.clearance(at)
    assert maps.bound_scale == 0.85
    echoes = np.array([o.first_echo for o in maps.received], dtype=float)
    later = np.array(sorted(d.index for d in maps.log
                            if d.echo is not None and d.index >= maps.start_count))
    assert len(later) > 20 and all(d.scale == 0.85 for d in maps.log if d.index in later)
    # the bound is the hull of the disks: at the position of an echo the gate let in it is
    # at least its disk (echo·scale − tolerance), and scaled never above the unscaled one
    tol = cfg.explorer.echo_tolerance
    assert np.all(scaled[later] >= 0.85 * echoes[later] - tol - 1e-9)
    assert np.all(scaled <= full + 1e-9)
    k_scaled = maps.clearance.mask(0.0)
    assert not np.any(k_scaled & ~k_full)
    assert np.count_nonzero(k_scaled) < 0.9 * np.count_nonzero(k_full)
    # the start measurements are heard at the model's distances (the robot was set down
    # at least the safety margin from the edges)
    np.testing.assert_allclose(scaled[0], echoes[0] - tol, atol=0.01)


def test_the_maps_heard_with_a_distance_scale_hear_every_distance_scaled():
    """distance_scale κ: the mapper's radius grid and the bound take κ·d where they took d;
    `received` keeps the records as the sensor gave them, and κ = 1 gives the maps back."""
    cfg = Config().replace(**{**SMALL, "explorer.max_distance": 0.6})
    run = build(cfg)
    run.explorer.run()
    maps = run.maps
    at = np.array(maps.mapper.positions)
    before = _maps_state(maps)
    raw = list(maps.received)
    assert maps.reheard(raw, distance_scale=0.9)
    assert maps.distance_scale == 0.9 and maps.received == raw
    echoes = np.array([o.first_echo for o in raw], dtype=float)
    mapped = np.array([o.first_echo if o.first_echo is not None else np.nan
                       for o in maps.gated], dtype=float)
    kept = np.isfinite(mapped)
    assert kept.sum() > 20
    np.testing.assert_allclose(mapped[kept], 0.9 * echoes[kept], rtol=1e-12)
    np.testing.assert_allclose(maps.gated[5].r_grid, 0.9 * raw[5].r_grid, rtol=1e-12)
    # the bound's clearance at each measurement is at most its scaled disk
    assert maps.clearance.clearance(at)[kept].max() <= 0.9 * echoes.max() + 1e-9
    assert maps.reheard(raw, distance_scale=1.0)
    for a, b in zip(before, _maps_state(maps), strict=True):
        np.testing.assert_array_equal(a, b)


def test_confidence_rules():
    online = OnlinePropagation(Config())
    cg = online.stated_cg
    assert online.bound_scale == pytest.approx(0.85)
    assert "σ(c_g)" in online._judge(cg, 0.02 * cg)
    assert "outside ±15 %" in online._judge(0.8 * cg, 0.001 * cg)
    assert "waits" in online._judge(0.95 * cg, 0.002 * cg)   # the first plausible one
    assert "differs" in online._judge(0.95 * cg * (1 + 1.5 * AGREEMENT[1]), 0.002 * cg)
    online._previous = (0.95 * cg, 0.002 * cg)
    assert online._judge(0.95 * cg * (1 + 0.5 * AGREEMENT[0]), 0.002 * cg) == ""


def test_the_bound_relaxes_step_by_step_up_to_the_stated_models():
    online = OnlinePropagation(Config())
    xy = np.column_stack([np.linspace(0.2, 0.3, 5), np.full(5, 0.2)])
    scales = []
    while online.relax(xy):
        scales.append(online.bound_scale)
    np.testing.assert_allclose(scales, [0.90, 0.95, 1.0])
    assert [c.note[-4:] for c in online.history] == ["0.90", "0.95", "1.00"]
    assert online.history[0].path_m == pytest.approx(0.1) and online.history[0].revised


def test_waves_faster_than_the_model_do_not_box_the_robot_in_at_the_start():
    """Waves 8 % faster: the model's distances are 7.4 % short, and × 0.85 the disks of
    the first measurements after the start (20 cm from two edges) stay inside the margin.
    Without the widening, runs stopped at once (tuning seed 0: 0.38 m, 6.7 % coverage); with
    set-aside points released in the small safe region instead, report seed 10001 shuffled
    there at 7 % coverage and the bound never widened. Now it widens and the run goes on."""
    cfg = Config().replace(**{"simulation.velocity_scale": 1.08, "propagation.online": True,
                              "explorer.max_distance": 1.5, "seed": 10001})
    result = run_exploration(cfg)
    notes = [c["note"] for c in result.propagation["online"]["checkpoints"]]
    assert any(n.startswith("no valid frontier") for n in notes)
    assert result.stopped_because == "max_distance" and result.coverage[-1] > 0.3
    assert result.min_edge_distance_m >= 0.05


def test_a_path_too_short_leaves_the_bound_conservative():
    cfg = Config().replace(**{**SMALL, "propagation.online_first": 8})
    online = OnlinePropagation(cfg)
    z = np.zeros(online.n_samples)
    for _ in range(8):
        online.mapped(z)
    assert online.due()
    xy = np.column_stack([np.linspace(0.3, 0.3 + 0.8 * MIN_PATH, 8), np.full(8, 0.3)])
    assert online.revise(xy) is None
    assert online.bound_scale == pytest.approx(0.85) and not online.due()
    assert online.history[-1].note.startswith("path 0.40 m")


def test_exploring_a_mismatched_plate_learns_its_model():
    """Waves 8 % slower on a 5.2 mm plate that states 6 mm (A0 group velocity 10.1 % below
    the stated one): the run ends with c_g within 1 % of the truth, the sensor never within
    5 cm of an edge, and every corner within 1.5 cm (tuning seed 3)."""
    cfg = Config().replace(**{**MISMATCH, "seed": 3})
    result = run_exploration(cfg)
    true = a0_group_velocity(cfg, PropagationParams(0.92, 0.0052))
    p = result.propagation
    assert p is not None and p["online"]["bound_scale"] == 1.0
    assert abs(p["a0_group_velocity_m_s"] / true - 1.0) < 0.01
    assert any(c["revised"] and c["note"] == "model changed"
               for c in p["online"]["checkpoints"])
    assert result.coverage[-1] >= 0.8 and result.min_edge_distance_m >= 0.05
    assert max_corner_error(result.plate_estimate, result.plate_true) <= 0.015
    assert result.to_json()["propagation"]["online"]["records_mapped"] == result.steps


def test_a_pose_backend_without_a_scale_variable_keeps_the_stated_model_and_says_why():
    """Positions smoothed on the echoes cannot calibrate the echoes' scale: with the EKF the
    run keeps the stated model and result.json says so."""
    cfg = Config().replace(**{**SMALL, "backend.kind": "ekf",
                              "explorer.max_distance": 0.2, "propagation.online": True})
    run = build(cfg)
    assert run.propagation is None and run.maps.bound_scale == 1.0
    result = result_of(run, run.explorer.run())
    assert "needs a tracker" in result.to_json()["propagation"]["online"]["skipped_because"]


def test_the_factor_graph_learns_the_distance_scale_through_the_sensor_offset():
    """Factor graph, unicycle (sensor 32 cm ahead of the rotation centre), waves 8 % slower
    on a 5.2 mm plate stated as 6 mm (c_g −10.1 %): κ̂ is the true c_g over the stated one,
    the maps take the echoes times κ̂, and result.json reports c_g with its std. Seed 2 (the
    small plate, 3 m): κ̂ 0.8966 ± 0.0152 for 0.8989 (c_g −0.25 %; the small plate allows
    only short swings), the maps at 0.8935, ATE 0.44 cm, corners 0.73 cm, 14.8 cm from the
    edges at the closest."""
    cfg = Config().replace(**{**SMALL, **MISMATCH, "backend.kind": "factor-graph",
                              "robot.kind": "unicycle", "explorer.max_distance": 3.0})
    run = build(cfg)
    result = result_of(run, run.explorer.run())
    true_cg = a0_group_velocity(cfg, PropagationParams(0.92, 0.0052))
    p = result.to_json()["propagation"]
    kappa, sigma = run.session.echo_scale()
    assert p["online"]["method"] == "factor-graph distance scale"
    assert p["distance_scale"] == kappa and p["online"]["rescales"] >= 1
    # the maps follow κ̂ to within max(SCALE_TOLERANCE, SCALE_SIGMAS·σ_κ)
    assert abs(run.maps.distance_scale / kappa - 1.0) <= max(
        SCALE_TOLERANCE, SCALE_SIGMAS * sigma / kappa) + 1e-12
    assert p["online"]["maps_distance_scale"] == run.maps.distance_scale
    assert p["a0_group_velocity_sigma_m_s"] == pytest.approx(sigma * p[
        "stated_a0_group_velocity_m_s"], rel=1e-9) and sigma < 0.025
    assert p["a0_group_velocity_m_s"] == pytest.approx(
        true_cg, abs=2 * p["a0_group_velocity_sigma_m_s"])
    assert result.min_edge_distance_m >= 0.05
    assert result.slam["ate_raw_m"] <= 0.02 and result.slam["corner_raw_m"] <= 0.02
    # with no valid frontier the engine widens the bound by RELAX_STEP, up to 1
    bound, rescales = run.maps.bound_scale, run.session.rescales
    assert bound < 1.0 and run.session.widen_bound()
    assert run.maps.bound_scale == pytest.approx(min(1.0, bound + RELAX_STEP))
    assert run.session.rescales == rescales + 1
    while run.maps.bound_scale < 1.0:
        assert run.session.widen_bound()
    assert not run.session.widen_bound()


def test_tracker_fixes_give_the_particle_robot_its_length_scale():
    """The particle robot carries its sensor at the rotation centre: no length the wheels
    do not scale, so κ only follows the odometry's 5 % prior (σ_κ ≈ 0.04). A tracker pose
    every 100 measurements (backend.tracker_fix_every; 3 in this 4 m run) is one: on the
    default plate, combined mismatch, seed 2, κ̂ 0.8969 ± 0.0084 (c_g −0.22 %), ATE 0.36 cm
    and corners 0.59 cm, against 0.8864 ± 0.0414 (c_g −1.4 %), 2.05 and 3.86 cm without."""
    base = {**MISMATCH, "seed": 2, "backend.kind": "factor-graph", "explorer.max_distance": 4.0}
    runs = {}
    for every in (0, 100):
        cfg = Config().replace(**base, **{"backend.tracker_fix_every": every})
        run = build(cfg)
        runs[every] = (run, result_of(run, run.explorer.run()))
    true_cg = a0_group_velocity(cfg, PropagationParams(0.92, 0.0052))
    run, result = runs[100]
    kappa, sigma = run.session.echo_scale()
    assert run.localizer.fixes >= 2 and sigma <= 0.012
    assert result.tracker_fixes == run.localizer.fixes
    assert result.to_json()["tracker_fixes"] == run.localizer.fixes
    assert result.to_json()["propagation"]["a0_group_velocity_m_s"] == pytest.approx(
        true_cg, rel=0.01)
    assert result.slam["ate_raw_m"] <= 0.01 and result.slam["corner_raw_m"] <= 0.015
    assert result.min_edge_distance_m >= 0.05
    blind, blind_result = runs[0]
    assert blind.localizer.fixes == 0 and blind.session.echo_scale()[1] >= 0.03
    assert blind_result.slam["corner_raw_m"] > result.slam["corner_raw_m"]
