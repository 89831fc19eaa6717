"""Fault injectors (explorer/sim/faults.py) and the loop's safety behaviour under faults
(explorer/engine/safeguard.py): rates over seeded draws, what each fault does, how a run ends."""

import numpy as np
import pytest

from explorer.engine.explorer import STOP_ACQUISITION, STOP_MAX_DISTANCE
from explorer.engine.safeguard import (
    STOP_INCONSISTENT,
    STOP_SIGNAL_LOST,
    STOP_TRACKER_LOST,
    Safeguard,
)
from explorer.sim.faults import (
    JUMP_RANGE,
    LONG_EXCESS,
    SCENARIOS,
    SHORT_FACTOR,
    DaqFault,
    EchoFault,
    FaultWrap,
    TagFault,
    configure,
    fault_rng,
)
from explorer.sim.run import build, result_of
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, HardwareError
from ugw_slam.sensing.observation import EchoObservation

SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3}
N = 1000
#: 10 % over 1000 seeded draws: binomial std 0.95 %, the tolerance is > 3 std
RATE, RATE_TOL = 0.1, 0.03
D_TRUE = 0.3


class FixedPipeline:
    """Always the same observation with d* = D_TRUE."""

    def __init__(self):
        r = np.linspace(0.005, 2.0, 400)
        self.obs = EchoObservation(r, np.zeros_like(r), np.zeros_like(r), D_TRUE)
        self.r_grid = r

    def process(self, signal):
        return self.obs


class FixedTracker:
    """A tracker that always reports the same sensor position and heading."""

    def __init__(self, xy, heading=0.3):
        self.xy, self.yaw = np.asarray(xy, dtype=float), heading

    def sensor_xy(self):
        return self.xy

    def heading(self):
        return self.yaw


def _echo_fault(kind, rate=RATE, seed=0):
    return EchoFault(FixedPipeline(), kind, rate, fault_rng(seed, kind), lambda: D_TRUE)


@pytest.mark.parametrize("kind", ["long", "short", "drop"])
def test_echo_faults_fire_at_their_rate_with_the_stated_values(kind):
    fault = _echo_fault(kind)
    echoes = np.array([np.nan if (e := fault.process(None).first_echo) is None else e
                       for _ in range(N)])
    changed = np.isnan(echoes) | (echoes != D_TRUE)
    assert fault.draws == N and fault.hits == int(changed.sum())
    assert abs(fault.hits / N - RATE) < RATE_TOL
    bad = echoes[changed]
    if kind == "long":
        assert np.all((bad >= D_TRUE + LONG_EXCESS[0]) & (bad <= D_TRUE + LONG_EXCESS[1]))
    elif kind == "short":
        assert np.all((bad >= D_TRUE * SHORT_FACTOR[0]) & (bad <= D_TRUE * SHORT_FACTOR[1]))
    else:
        assert np.all(np.isnan(bad))
    assert fault.r_grid is fault.pipeline.r_grid        # the rest of the pipeline shows through


def test_injectors_are_seeded_per_run_and_per_scenario():
    a, b, c = _echo_fault("long", seed=3), _echo_fault("long", seed=3), _echo_fault("long", seed=4)
    seq = [[f.process(None).first_echo for _ in range(200)] for f in (a, b, c)]
    assert seq[0] == seq[1] and seq[0] != seq[2]
    assert fault_rng(0, "tag_jump").random() != fault_rng(0, "tag_dropout").random()


def test_tag_noise_has_the_stated_std():
    truth = np.array([0.4, 0.3])
    fault = TagFault(FixedTracker(truth), "noise", 0.01, fault_rng(0, "tag_noise"))
    err = np.array([fault.sensor_xy() - truth for _ in range(N)])
    assert fault.hits == N
    assert fault.heading() == 0.3                       # the heading passes through
    np.testing.assert_allclose(err.std(axis=0), 0.01, rtol=0.1)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=0.001)


@pytest.mark.parametrize("kind", ["dropout", "jump"])
def test_tag_dropouts_and_jumps_fire_at_their_rate(kind):
    truth = np.array([0.4, 0.3])
    fault = TagFault(FixedTracker(truth), kind, RATE, fault_rng(0, kind))
    readings = np.array([fault.sensor_xy() for _ in range(N)])
    if kind == "dropout":
        hit = np.isnan(readings).any(axis=1)
        assert np.isnan(readings[hit]).all()
    else:
        moved = np.hypot(*(readings - truth).T)
        hit = moved > 0
        assert np.all((moved[hit] >= JUMP_RANGE[0]) & (moved[hit] <= JUMP_RANGE[1]))
    assert int(hit.sum()) == fault.hits and abs(fault.hits / N - RATE) < RATE_TOL
    np.testing.assert_array_equal(readings[~hit], np.broadcast_to(truth, readings[~hit].shape))


def test_daq_timeouts_and_nan_records_fire_at_their_rate():
    record = np.ones(100)
    timeout = DaqFault(lambda xy: record, "timeout", RATE, fault_rng(0, "daq_timeout"))
    raised = 0
    for _ in range(N):
        try:
            timeout(None)
        except HardwareError:
            raised += 1
    assert raised == timeout.hits and abs(raised / N - RATE) < RATE_TOL
    nan = DaqFault(lambda xy: record, "nan", RATE, fault_rng(0, "daq_nan"))
    bad = np.array([np.isnan(nan(None)).any() for _ in range(N)])
    assert int(bad.sum()) == nan.hits and abs(nan.hits / N - RATE) < RATE_TOL
    assert np.all(record == 1.0)                          # the source record is not touched


def test_configuration_level_scenarios_and_bad_strengths():
    cfg = Config()
    assert configure(cfg, "wheel_slip", 0.1).robot.slip_noise == 0.1
    assert configure(cfg, "model_mismatch", 0.03).simulation.velocity_scale == pytest.approx(0.97)
    assert configure(cfg, "outlier_long", 0.1) == cfg
    with pytest.raises(ConfigError, match="scenario outlier_long: strength must be in"):
        configure(cfg, "outlier_long", 1.5)
    with pytest.raises(ConfigError, match="scenario tag_noise: strength must be a number"):
        configure(cfg, "tag_noise", "loud")
    with pytest.raises(ConfigError, match="'gremlins': unknown"):
        configure(cfg, "gremlins", 0.1)
    assert set(SCENARIOS) >= {"none", "outlier_long", "outlier_short", "dropped_echo",
                              "tag_noise", "tag_dropout", "tag_jump", "daq_timeout", "daq_nan",
                              "wheel_slip", "model_mismatch", "thickness_mismatch",
                              "transducer_shift", "attenuation"}


def test_unknown_plate_scenarios_change_the_simulated_truth_only():
    cfg = Config()
    d = cfg.plate.thickness
    assert [(SCENARIOS[n].default, SCENARIOS[n].lo, SCENARIOS[n].hi, SCENARIOS[n].unit)
            for n in ("thickness_mismatch", "transducer_shift", "attenuation")] == [
        (0.15, -0.2, 0.3, "relative thickness error"),
        (0.1, -0.3, 0.3, "relative centre-frequency shift"),
        (3.0, 0.0, 20.0, "dB/m")]
    thin = configure(cfg, "thickness_mismatch", 0.15)
    assert thin.simulation.thickness == pytest.approx(0.85 * d)
    assert thin.plate.thickness == d                                  # the stated plate
    assert configure(cfg, "thickness_mismatch", -0.2).simulation.thickness == pytest.approx(
        1.2 * d)
    shifted = configure(cfg, "transducer_shift", 0.1).simulation
    assert shifted.transducer_center_shift == pytest.approx(0.1)
    assert shifted.transducer_bandwidth == pytest.approx(0.6)
    assert configure(cfg, "transducer_shift", -0.3).simulation.transducer_center_shift == (
        pytest.approx(-0.3))
    assert configure(cfg, "attenuation", 3.0).simulation.attenuation_db_per_m == 3.0
    assert configure(cfg, "attenuation", 20.0).simulation.attenuation_db_per_m == 20.0
    for name, strength in (("thickness_mismatch", 0.15), ("transducer_shift", 0.1),
                           ("attenuation", 3.0)):
        changed = configure(cfg, name, strength)
        assert changed.propagation == cfg.propagation                # the pipeline's model
        assert changed.replace(**{f"simulation.{k}": getattr(cfg.simulation, k) for k in (
            "thickness", "transducer_center_shift", "transducer_bandwidth",
            "attenuation_db_per_m")}) == cfg                          # nothing else changed
    for name, bad, shown in (("thickness_mismatch", 0.31, r"\[-0.2, 0.3\]"),
                             ("thickness_mismatch", -0.25, r"\[-0.2, 0.3\]"),
                             ("transducer_shift", 0.4, r"\[-0.3, 0.3\]"),
                             ("attenuation", -1.0, r"\[0, 20\]"),
                             ("attenuation", 25.0, r"\[0, 20\]")):
        with pytest.raises(ConfigError, match=f"scenario {name}: strength must be in {shown}"):
            configure(cfg, name, bad)


#: sensor positions on the default 1.7 m × 1.0 m plate, 0.2-0.3 m from the nearest edge
ECHO_AT = ((0.5, 0.25), (0.85, 0.2), (0.3, 0.3), (1.4, 0.7))
#: tolerance on the ratio of the first echoes, under a third of the +2.7 % effect at
#: ε = 0.15 (measured 1.028-1.032 over seeds 0, 1, 7: the phase mismatch adds a little)
RATIO_TOL = 0.008


def test_a_thinner_true_plate_lengthens_the_first_echo_by_the_a0_velocity_ratio():
    # the pipeline converts the round trip with the stated plate's A0 group velocity, so
    # d*(thin) / d*(matched) ≈ c_g,A0(f_c·d) / c_g,A0(f_c·0.85 d)
    from explorer.sim.world import SimulatedWorld
    from ugw_slam.estimation.calibration import a0_group_velocity
    from ugw_slam.physics.propagation import config_params
    from ugw_slam.sensing.pipeline import SensingPipeline

    matched = Config()
    thin = configure(matched, "thickness_mismatch", 0.15)
    expected = a0_group_velocity(matched) / a0_group_velocity(
        matched, config_params(thin, "simulation"))
    assert expected == pytest.approx(1.027, abs=0.001)
    echoes = {}
    for name, cfg in (("matched", matched), ("thin", thin)):
        world, pipeline = SimulatedWorld(cfg), SensingPipeline.from_config(cfg)
        echoes[name] = np.array([pipeline.process(world.record(np.array(xy))).first_echo
                                 for xy in ECHO_AT])
    truth = np.array([world.simulator.nearest_edge_distance(np.array([xy])) for xy in ECHO_AT])
    np.testing.assert_allclose(echoes["matched"], truth, atol=0.002)
    np.testing.assert_allclose(echoes["thin"] / echoes["matched"], expected, atol=RATIO_TOL)
    assert np.all(echoes["thin"] > echoes["matched"] + 0.004)      # ≥ 4 mm long at 0.2 m


# -- the safeguard --------------------------------------------------------------------

def test_pose_jump_lost_pose_and_tracker_lost():
    sg = Safeguard(np.array([0.3, 0.3]), pose_jump_tolerance=0.04, max_pose_losses=3)
    assert sg.check_pose([0.32, 0.3], travelled=0.02) is not None       # a plausible move
    assert sg.check_pose([0.44, 0.3], travelled=0.04) is None           # 12 cm after 2 cm
    assert sg.pose_jumps == 1 and sg.stop_reason() == ""
    assert sg.check_pose([np.nan, np.nan], travelled=0.06) is None      # LOST
    assert sg.lost_poses == 1 and sg.stop_reason() == ""
    # after 6 cm of travel since the last accepted pose, 9 cm away is allowed (6 + 4 cm)
    np.testing.assert_array_equal(sg.check_pose([0.41, 0.3], travelled=0.08), [0.41, 0.3])
    for k in range(3):                       # a frozen tracker: never re-anchored
        assert sg.check_pose([1.0, 1.0], travelled=0.10 + 0.02 * k) is None
    assert sg.stop_reason() == STOP_TRACKER_LOST and sg.reanchors == 0


def test_a_jump_that_passed_is_healed_by_consistent_readings():
    # a 5 cm jump after 2 cm of travel passes (≤ 2 + 4 cm) and becomes the anchor; the true
    # readings then look like jumps from it until REANCHOR_AGREEMENTS of them agree
    sg = Safeguard(np.array([0.0, 0.0]), pose_jump_tolerance=0.04)
    assert sg.check_pose([0.02, 0.05], travelled=0.02) is not None     # true (0.02, 0)
    truth = [[0.04 + 0.02 * k, -0.10] for k in range(4)]               # the robot drives on
    accepted = [sg.check_pose(p, travelled=0.04 + 0.02 * k) for k, p in enumerate(truth)]
    assert [a is None for a in accepted] == [True, True, False, False]
    assert sg.reanchors == 1 and sg.pose_jumps == 2
    np.testing.assert_array_equal(sg.last_xy, truth[-1])


def test_inconsistent_estimate_from_rejected_echoes_and_jumps():
    sg = Safeguard(np.zeros(2), window=10, max_rejected_echo_share=0.5, max_rejected_echoes=100)
    for k in range(10):
        sg.note_echo(k >= 5)                 # 5 of 10 rejected: not above the share
    assert sg.stop_reason() == ""
    sg.note_echo(True)                       # 6 of the last 10
    assert sg.stop_reason() == STOP_INCONSISTENT
    sg = Safeguard(np.zeros(2), window=100, max_rejected_echoes=3)
    for rejected in (True, True, False, True, True):
        sg.note_echo(rejected)
    assert sg.stop_reason() == ""            # never 3 in a row
    sg.note_echo(True)
    assert sg.stop_reason() == STOP_INCONSISTENT
    sg = Safeguard(np.zeros(2), window=4, max_pose_jump_share=0.5, max_pose_losses=100)
    for k in range(4):
        sg.check_pose([1.0, 0.0] if k % 2 else [0.0, 0.0], travelled=0.0)
    assert sg.stop_reason() == ""            # 2 jumps in 4
    sg.check_pose([1.0, 0.0], travelled=0.0)
    assert sg.stop_reason() == STOP_INCONSISTENT


class JumpingTracker:
    """The run's tracker, with every reading after the first `honest` ones moved by
    `offset`."""

    def __init__(self, tracker, honest, offset):
        self.tracker, self.honest, self.offset = tracker, honest, np.asarray(offset)
        self.readings = 0

    def sensor_xy(self):
        self.readings += 1
        xy = self.tracker.sensor_xy()
        return xy if self.readings <= self.honest else xy + self.offset

    def heading(self):
        return self.tracker.heading()


def test_a_pose_jump_is_not_mapped():
    def jump(raw, world):
        raw.tracker = JumpingTracker(raw.tracker, 1, [0.10, 0.0])
        return raw

    run = build(Config().replace(**SMALL), wrap=jump)
    assert run.explorer.measure() == ""
    before = run.maps.mapper.probability.copy()
    est = run.localizer.sensor_xy.copy()
    np.testing.assert_array_equal(est, run.world.robot.sensor_xy)   # the honest reading
    assert run.explorer.measure() == ""
    assert run.localizer.tracker.readings == 2
    assert run.explorer.safeguard.pose_jumps == 1
    np.testing.assert_array_equal(run.localizer.sensor_xy, est)
    np.testing.assert_array_equal(run.maps.mapper.probability, before)
    assert run.maps.mapper.count == 1                                # not mapped
    assert len(run.explorer.log.distance_m) == 2             # the measurement is in the trace


def _faulty_run(name, strength, max_distance=0.4, seed=0, **overrides):
    cfg = configure(Config().replace(seed=seed, **SMALL, **overrides,
                                     **{"explorer.max_distance": max_distance}), name, strength)
    wrap = FaultWrap(name, strength, seed)
    run = build(cfg, wrap=wrap)
    return run, wrap.injector


def _explore(run):
    return result_of(run, run.explorer.run())


def test_daq_timeouts_are_retried_then_stop_the_run():
    run, fault = _faulty_run("daq_timeout", 1.0)
    result = _explore(run)
    assert result.stopped_because == STOP_ACQUISITION and result.steps == 0
    assert len(run.explorer.log.acquisition_faults) == fault.hits == 4   # 1 attempt + 3 retries
    run, fault = _faulty_run("daq_timeout", 0.4)
    result = _explore(run)
    assert fault.hits > 0 and result.stopped_because in (STOP_ACQUISITION, STOP_MAX_DISTANCE)
    assert len(run.explorer.log.acquisition_faults) == fault.hits


def test_nan_records_are_lost_measurements_and_the_run_goes_on():
    run, fault = _faulty_run("daq_nan", 0.3)
    result = _explore(run)
    safeguard = run.explorer.safeguard
    assert result.stopped_because == STOP_MAX_DISTANCE
    assert fault.hits > 0 and safeguard.lost_records == fault.hits
    assert "NaN or inf at sample" in safeguard.last_signal_error
    assert sum(e is None for e in result.echo_m) >= fault.hits
    assert result.coverage[-1] > 0.2
    # nothing mapped: the run stops after max_lost_records (here below the 3 bootstrap
    # measurements, after which a run without any in-plate cell has no frontier)
    run, fault = _faulty_run("daq_nan", 1.0, **{"explorer.max_lost_records": 2})
    result = _explore(run)
    assert result.stopped_because == STOP_SIGNAL_LOST
    assert result.steps == 1 and not run.maps.mapper.in_plate.any()  # the stopping one: untraced


def test_a_tracker_that_keeps_jumping_stops_the_run():
    run, fault = _faulty_run("tag_jump", 1.0, **{"explorer.max_pose_losses": 2})
    result = _explore(run)
    assert result.stopped_because == STOP_TRACKER_LOST
    max_losses = run.world.config.explorer.max_pose_losses
    assert run.explorer.safeguard.pose_jumps == fault.hits == max_losses == 2
    assert not run.maps.mapper.in_plate.any()


def test_lost_records_in_slam_mode_map_each_measurement_at_its_own_pose():
    # a refused record gives the backend a pose (odometry, no echo) but the maps nothing;
    # a rebuild must still put each stored measurement at its own smoothed pose (before,
    # it zipped all poses with the fewer observations and raised)
    from ugw_slam.core.geometry import sensor_position
    from ugw_slam.mapping.mapper import PlateMapper

    run, fault = _faulty_run("daq_nan", 0.2, max_distance=2.0,
                             **{"backend.kind": "factor-graph",
                                "backend.rebuild_tolerance": 0.001})
    result = _explore(run)
    assert result.stopped_because in (STOP_MAX_DISTANCE, "no_valid_frontier")
    poses, mapper = run.session.poses(), run.maps.mapper
    assert fault.hits > 0 and run.session.rebuilds > 0
    assert mapper.count == len(run.maps.pose_index) == len(poses) - fault.hits
    at = sensor_position(poses[np.array(run.maps.pose_index)], run.world.robot.sensor_offset)
    np.testing.assert_allclose(mapper.positions, at, atol=1e-12)
    cfg = run.world.config
    fresh = PlateMapper(cfg, run.world.spec, grid=cfg.explorer.grid)
    fresh.rebuild(at, list(mapper.observations))
    np.testing.assert_allclose(result.plate_estimate.corners, fresh.estimate().plate.corners,
                               atol=1e-9)
    assert result.coverage[-1] > 0.5 and result.min_edge_distance_m > 0.05
