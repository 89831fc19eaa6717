"""No tracker fault drives the sensor off the plate, and a capped run stops at its cap
(issue 19): the two `ugw stress` runs that left the plate (tag_noise seed 65, tag_jump
seed 25), the mechanisms behind their fixes (explorer/engine/safeguard.py: commanded-motion
pose test, position spread; explorer/planning/planner.py: the way back into the safe cells,
the widened margin), and the unicycle run that stopped 4e-8 m short of explorer.max_distance.
"""

import numpy as np
import pytest

from explorer.engine.explorer import STOP_MAX_DISTANCE
from explorer.engine.localizers import TrackerLocalizer
from explorer.engine.safeguard import Safeguard
from explorer.experiments.benchmark import SAFETY_DISTANCE_M
from explorer.experiments.stress import FaultRun
from explorer.planning.planner import POSE_SIGMAS
from explorer.sim.run import build, result_of
from explorer.sim.world import STOP_OFF_PLATE
from ugw_slam.core.config import Config

SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3}


# -- the two stress runs that left the plate ------------------------------------------------

@pytest.mark.parametrize(("scenario", "strength", "seed", "cap"), [
    ("tag_noise", 0.01, 65, 3.0),   # left the plate after 2.28 m (min edge −0.01 cm)
    ("tag_jump", 0.1, 25, 2.5),     # left the plate after 1.59 m (min edge −0.24 cm)
])
def test_the_tracker_fault_runs_that_left_the_plate_stay_on_it(scenario, strength, seed, cap):
    config = Config().replace(seed=seed, **{"explorer.max_distance": cap})
    result = FaultRun(scenario, strength)(config)
    assert result.stopped_because != STOP_OFF_PLATE
    assert result.min_edge_distance_m >= SAFETY_DISTANCE_M
    assert result.min_edge_distance_m >= 0.12          # measured 15.0 and 18.0 cm


# -- the pose test: the commanded motion, not only the path length --------------------------

def test_a_reading_off_the_commanded_motion_is_a_jump():
    # tag_jump seed 25: one reading refused, then a 7.6 cm jump against the motion passed
    # |p − p_j| ≤ (s − s_j) + 4 cm = 8 cm; the drive commands put the sensor 7.6 cm away
    sg = Safeguard(np.zeros(2), pose_jump_tolerance=0.04)
    sg.drove([0.10, 0.0], 0.02)
    assert sg.check_pose([0.02, 0.15], travelled=0.02) is None      # a jump, refused
    np.testing.assert_allclose(sg.predicted, [0.02, 0.0])           # the belief meanwhile
    sg.drove([0.10, 0.0], 0.02)
    assert sg.check_pose([0.04 - 0.076, 0.0], travelled=0.04) is None
    assert sg.pose_jumps == 2
    np.testing.assert_allclose(sg.predicted, [0.04, 0.0])
    np.testing.assert_allclose(sg.check_pose([0.045, 0.01], travelled=0.04), [0.045, 0.01])
    # a command that reaches its target puts the prediction there
    sg.drove([0.06, 0.01], 0.015)
    np.testing.assert_allclose(sg.predicted, [0.06, 0.01])


class Readings:
    """A tracker that reports the given positions in turn."""

    def __init__(self, positions):
        self.positions = [np.asarray(q, dtype=float) for q in positions]

    def sensor_xy(self):
        return self.positions.pop(0)

    def heading(self):
        return 0.0


def test_a_reanchoring_reading_moves_the_belief_but_is_not_mapped():
    # tag_jump seed 5: three jumps in a row, 3.6 and 3.1 cm apart, re-anchored 7.7 cm off;
    # the next true readings took the anchor back, but the disk mapped there stayed in the
    # hull and let the sensor within 10.1 cm of an edge
    truth = [np.array([0.02 * k, 0.0]) for k in range(1, 9)]
    jumps = {2: [-0.011, 0.056], 3: [0.024, 0.048], 4: [0.011, 0.076]}
    sg = Safeguard(np.zeros(2), pose_jump_tolerance=0.04)
    localizer = TrackerLocalizer(Readings([x + jumps.get(k, 0.0) for k, x in enumerate(truth)]),
                                 sg, np.zeros(2))
    fixes = []
    for k, x in enumerate(truth):
        sg.drove(x, 0.02)
        fixes.append(localizer.locate(None, 0.02 * (k + 1)))
    # the third jump re-anchors; the true readings after it are jumps until the prediction,
    # driven towards the true targets, is back within the tolerance
    assert [f.mappable for f in fixes] == [True, True, False, False, False, False, False, True]
    assert sg.reanchors == 1 and sg.pose_jumps == 4
    np.testing.assert_allclose(fixes[4].sensor_xy, truth[4] + jumps[4])   # believed, unmapped
    np.testing.assert_allclose(fixes[7].sensor_xy, truth[7])


class LostAfter:
    """The run's tracker, LOST (NaN) after its first `honest` readings."""

    def __init__(self, tracker, honest):
        self.tracker, self.honest, self.readings = tracker, honest, 0

    def sensor_xy(self):
        self.readings += 1
        return self.tracker.sensor_xy() if self.readings <= self.honest else np.full(2, np.nan)

    def heading(self):
        return self.tracker.heading()


def test_refused_readings_leave_the_prediction_as_the_planners_position():
    def lost(raw, world):
        raw.tracker = LostAfter(raw.tracker, 3)
        return raw

    run = build(Config().replace(**SMALL, **{"explorer.max_pose_losses": 4}), wrap=lost)
    result = result_of(run, run.explorer.run())
    assert result.stopped_because == "tracker_lost"
    # four LOST readings after 3 start ones: the belief followed the drive commands
    np.testing.assert_allclose(run.localizer.sensor_xy, run.world.robot.sensor_xy, atol=1e-9)
    assert np.hypot(*(run.world.robot.sensor_xy - run.world.start)) > 0.05


def test_the_position_spread_measures_the_tracker_noise_and_widens_the_margin():
    rng = np.random.default_rng(0)
    sg, x = Safeguard(np.zeros(2), window=20), np.zeros(2)
    for k in range(400):                        # 2 cm steps, each towards its target
        x = x + [0.02, 0.0]
        sg.drove(x, 0.02)
        sg.check_pose(x + rng.normal(0.0, 0.01, 2), travelled=0.02 * (k + 1))
        if k == 18:                             # 19 readings: too few to act on
            assert sg.pose_spread() == 0.0
    # the residual holds n_k and part of n_j (the step starts from a noisy reading): σ̂
    # lies between σ and √2 σ
    spread = sg.pose_spread()
    assert 0.010 < spread < 0.0142
    planner = build(Config().replace(**SMALL)).planner
    tolerance = planner.ex.echo_tolerance
    planner.widen(0.9 * tolerance / POSE_SIGMAS)    # within the disks' shrink: no widening
    assert planner.margin == planner.base_margin
    planner.widen(spread)
    assert planner.margin == pytest.approx(planner.base_margin + POSE_SIGMAS * spread - tolerance)
    assert planner.margin > planner.base_margin + 0.01
    planner.widen(0.0)
    assert planner.margin == planner.base_margin


def test_the_matched_tracker_has_no_spread():
    run = build(Config().replace(**SMALL, **{"explorer.max_distance": 1.0}))
    result_of(run, run.explorer.run())
    assert run.explorer.safeguard.pose_spread() < 1e-12
    assert run.planner.margin == run.planner.base_margin


# -- the way back into the safe cells ----------------------------------------------------

def test_a_sensor_believed_outside_the_safe_cells_goes_back_first():
    # tag_noise seed 65: believed a cell outside the safe cells, the sensor took a path that
    # stayed in the line of cells that lets it back but ran outwards, 1 cm deeper per
    # measurement, into the blind range
    run = build(Config().replace(**SMALL, **{"explorer.max_distance": 1.0}))
    result_of(run, run.explorer.run())
    planner, spec, clearance = run.planner, run.maps.spec, run.maps.clearance
    inside = run.world.robot.sensor_xy
    base = planner.safe(inside).copy()
    assert base[tuple(int(k[0]) for k in spec.index(inside))]
    # cells 1.5 cells outside the safe region, in-plate, with a frontier beyond them
    rows, cols = np.nonzero(run.maps.mapper.in_plate & ~base)
    xy = spec.origin + (np.column_stack([cols, rows]) + 0.5) * spec.cell
    c = clearance.clearance(xy)
    near = np.flatnonzero((c < planner.margin) & (c > planner.margin - 0.02))
    assert near.size > 10
    checked = 0
    for k in near[:: max(near.size // 12, 1)]:
        sensor = xy[k]
        run.maps.version += 1                     # as after a measurement taken there
        plan = planner.replan(sensor, run.localizer.heading())
        if isinstance(plan, str):
            continue
        checked += 1
        way = plan.path.waypoints
        np.testing.assert_array_equal(way[0], sensor)
        first = tuple(int(i[0]) for i in spec.index(way[1]))
        assert base[first]                                  # back into the safe cells
        assert np.all(clearance.clearance(way[1:]) >= clearance.clearance(sensor)[0])
    assert checked >= 10


# -- the unicycle at explorer.max_distance -----------------------------------------------

@pytest.mark.parametrize("slip", [0.0, 0.1])
def test_a_unicycle_run_at_the_cap_stops_for_the_cap(slip):
    # seed 1 stopped 3.7e-8 m short of 1 m and set every goal aside (no_valid_frontier); with
    # wheel slip, seed 0 stopped 1.2e-5 m short, below the 0.1 mm the unicycle drives
    seed = 1 if slip == 0.0 else 0
    config = Config().replace(seed=seed, **{"robot.kind": "unicycle", "robot.slip_noise": slip,
                                            "explorer.max_distance": 1.0})
    run = build(config)
    result = result_of(run, run.explorer.run())
    assert result.stopped_because == STOP_MAX_DISTANCE
    assert result.distance_m[-1] == pytest.approx(1.0, abs=1e-6 if slip == 0.0 else 2e-4)
