"""The path-gain planner (explorer.planning.pathgain): union coverage along a path, the
case where it disagrees with the thesis' point gain, ambiguity of opposite sides, a run."""

import dataclasses

import numpy as np
import pytest

from explorer.planning.pathgain import (
    PathGainParams,
    PathGainStrategy,
    ambiguous_axes,
    gain_cells,
    side_support,
    silent_sides,
    swept_cells,
)
from explorer.planning.strategies import (
    STRATEGIES,
    PlanningContext,
    make_strategy,
    replan_distance,
    utilities,
)
from explorer.planning.utility import gain_radius, information_gain
from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec


def pathgain(**params):
    return PathGainStrategy(PathGainParams(**params))


def replan(strategy, context, seed=0):
    """One replan as the engine makes it: `choose`, then `accept` of the choice."""
    k = strategy.choose(context, np.random.default_rng(seed))
    strategy.accept(context, k)
    return k


def at(context, xy):
    """The same context with the sensor at `xy`."""
    return dataclasses.replace(context, sensor_xy=np.asarray(xy, dtype=float))


def test_registered_and_built_by_the_factory():
    assert "pathgain" in STRATEGIES
    assert STRATEGIES.get("pathgain").factory is PathGainStrategy
    s = make_strategy("pathgain")
    assert s.name == "pathgain" and s.multi_step and s.alpha == 0.7
    assert s.params == PathGainParams()


def test_swept_area_is_the_stadium_of_the_disks():
    # a 1 m path on the mid-line of a 4 × 1 m plate: every disk has radius 0.5 − ε = 0.46,
    # so the union of the disks at Δ … L is a stadium of length L − Δ = 0.98 m
    spec = GridSpec((0.0, 0.0), 0.01, (100, 400))
    plate = Plate.rectangle(4.0, 1.0)
    cells = gain_cells(np.full(spec.shape, 0.5), spec, plate, pool=1)
    assert cells.area.sum() == pytest.approx(4.0, rel=1e-9)        # all unlabelled
    covered = swept_cells(cells.xy, np.array([[1.5, 0.5]]), np.array([[2.5, 0.5]]), plate,
                          step=0.02, shrink=0.04)
    r = 0.46
    expected = 2 * r * 0.98 + np.pi * r**2
    assert covered[0] @ cells.area == pytest.approx(expected, rel=0.01)
    # a travel budget of 0.5 m ends the path half-way
    half = swept_cells(cells.xy, np.array([[1.5, 0.5]]), np.array([[2.5, 0.5]]), plate,
                       step=0.02, shrink=0.04, max_length=np.array([0.5]))
    assert half[0] @ cells.area == pytest.approx(2 * r * 0.48 + np.pi * r**2, rel=0.01)


def test_labelled_and_outside_cells_carry_no_gain():
    spec = GridSpec((0.0, 0.0), 0.01, (100, 100))
    prob = np.full(spec.shape, 0.5)
    prob[:, :50] = 0.05          # labelled in-plate
    prob[:10, :] = 0.95          # known outside
    cells = gain_cells(prob, spec, Plate.rectangle(1.0, 1.0), pool=2)
    assert cells.area.sum() == pytest.approx(0.5 * 0.9, rel=1e-9)
    with pytest.raises(GeometryError, match="probability"):
        gain_cells(prob[:50], spec, Plate.rectangle(1.0, 1.0))


def test_path_gain_prefers_a_goal_the_point_gain_does_not():
    # thin 3 × 0.6 m plate, all labelled except a small pocket next to the near goal A and a
    # band that the sensor crosses only on its way to the far goal B (not in B's own disk)
    spec = GridSpec((0.0, 0.0), 0.01, (60, 300))
    plate = Plate.rectangle(3.0, 0.6)
    x, y = spec.centers()
    prob = np.full(spec.shape, 0.001)
    prob[np.hypot(x - 1.9, y - 0.3) <= 0.1] = 0.5                # pocket: 0.031 m²
    prob[(x >= 0.95) & (x <= 1.2)] = 0.5                          # band: 0.15 m²
    sensor = np.array([1.5, 0.3])
    cand = np.array([[1.75, 0.3], [0.6, 0.3]])                    # A (0.25 m), B (0.9 m)
    point = information_gain(prob, spec, cand, gain_radius(cand, plate))
    assert point[0] > 10 * point[1]                               # eq. 3.13 wants A
    ctx = PlanningContext(cand, sensor, prob, spec, plate)
    assert int(np.argmax(utilities(ctx, plate, 0.0))) == 0
    one_goal = pathgain(top_k=0, cost_to_go=0.0, resolve_limit=0.0)
    score = one_goal.scores(ctx)
    # J = A / (L + L0): A's pocket 0.0314 m² / 0.35 m; B's band ≈ 0.25 × 0.54 m² / 1.0 m
    assert score[0] == pytest.approx(np.pi * 0.1**2 / 0.35, rel=0.05)
    assert score[1] == pytest.approx(0.25 * 0.54 / 1.0, rel=0.05)
    rng = np.random.default_rng(0)
    assert one_goal.choose(ctx, rng) == 1
    # a second goal can only add to a path's score (the "none" continuation is kept)
    lookahead = pathgain(cost_to_go=0.0, resolve_limit=0.0).scores(ctx)
    assert np.all(lookahead >= score - 1e-12)


def test_ambiguous_pairs_of_sides():
    square = Plate.rectangle(1.0, 1.0)
    assert len(ambiguous_axes(square, np.array([0.5, 0.5]), 0.04)) == 2
    axes = ambiguous_axes(square, np.array([0.5, 0.3]), 0.04)
    assert axes.shape == (1, 2) and abs(axes[0, 0]) == pytest.approx(1.0)   # left/right
    assert len(ambiguous_axes(square, np.array([0.2, 0.3]), 0.04)) == 0


def test_short_seeded_run_is_reproducible_and_safe():
    config = Config().replace(seed=3, **{"explorer.strategy": "pathgain",
                                         "explorer.max_distance": 0.5})
    a, b = run_exploration(config), run_exploration(config)
    assert a.strategy == "pathgain" and a.stopped_because == "max_distance"
    assert a.sensor_xy == b.sensor_xy and a.coverage == b.coverage
    assert a.min_edge_distance_m >= 0.05
    assert a.coverage[-1] > a.coverage[0] + 0.05


def test_remembered_sides_keep_the_larger_estimate_during_the_opening():
    # the estimate flips from the true 1.7 × 1.0 plate back to a 1 × 1 square whose unheard
    # right side hugs the known region: the gain keeps the right side at 1.7 for `memory`
    strategy = pathgain(memory=0.6)
    wide, square = Plate.rectangle(1.7, 1.0), Plate.rectangle(1.0, 1.0)
    spec = GridSpec((-0.1, -0.1), 0.02, (60, 100))
    cand = np.array([[0.5, 0.3], [0.3, 0.6], [0.6, 0.6]])
    first = PlanningContext(cand, np.array([0.2, 0.3]), np.full(spec.shape, 0.5), spec, wide)
    assert strategy.remembered(wide, strategy.recall(first)) is wide
    replan(strategy, first)                      # a gain replan: wide's sides are stored
    later = dataclasses.replace(first, plate_estimate=square)
    assert np.allclose(strategy.remembered(square, strategy.recall(later)).bounds,
                       (0.0, 0.0, 1.7, 1.0), atol=1e-9)
    # choosing alone remembers nothing: a fresh strategy asked the same has no wide sides
    fresh = pathgain(memory=0.6)
    fresh.choose(first, np.random.default_rng(0))
    assert fresh.remembered(square, fresh.recall(later)) is square
    moved = at(later, [0.8, 0.3])                # 0.6 m on from the accepted replan
    memory = strategy.recall(moved)
    assert memory.travelled == pytest.approx(0.6)
    assert strategy.remembered(square, memory) is square


def test_a_pair_heard_from_different_places_is_not_ambiguous():
    strategy = PathGainStrategy()
    sensor = np.array([0.68, 0.49])                 # midway between bottom and top
    wide = Plate.rectangle(1.7, 1.0)
    seen = np.array([[0.2 + t, 0.2 + 0.3 * t / 0.48] for t in (0.0, 0.24, 0.48)])
    assert len(strategy.ambiguous(wide, sensor, 0.0, seen)) == 0   # moved 0.3 m across it
    # a 1.7 × 0.39 estimate whose top is the mirror of the bottom echo: the sensor has only
    # moved along the pair, so the pair is still to resolve
    thin = Plate.rectangle(1.7, 0.39)
    seen = np.array([[x, 0.195] for x in (0.2, 0.5, 0.8)])
    axes = strategy.ambiguous(thin, np.array([0.8, 0.195]), 0.0, seen)
    assert axes.shape == (1, 2) and abs(axes[0, 1]) == pytest.approx(1.0)
    # a square estimate keeps both pairs open while the sensor sits at its centre
    square, centre = Plate.rectangle(1.0, 1.0), np.array([0.5, 0.5])
    seen = np.array([[t, t] for t in (0.2, 0.35, 0.5)])
    assert len(strategy.ambiguous(square, centre, 0.0, seen)) == 2
    assert len(strategy.ambiguous(square, centre, 0.6, seen)) == 0     # resolve_limit


def test_the_memory_holds_the_accepted_replans_only():
    # the positions at the accepted replans and the travel between them are what
    # `ambiguous` is given; a `choose` without `accept` leaves the memory as it was
    spec = GridSpec((-0.1, -0.1), 0.02, (60, 100))
    thin = Plate.rectangle(1.7, 0.39)
    cand = np.array([[1.0, 0.195], [1.2, 0.2]])
    ctx = PlanningContext(cand, np.array([0.2, 0.195]), np.full(spec.shape, 0.5), spec, thin,
                          heading=0.0)
    strategy = PathGainStrategy()
    for x in (0.2, 0.4):
        replan(strategy, at(ctx, [x, 0.195]))
    here = at(ctx, [0.6, 0.195])
    before = strategy.recall(here)
    strategy.choose(here, np.random.default_rng(0))
    strategy.choose(here, np.random.default_rng(1))
    memory = strategy.recall(here)
    for field in dataclasses.fields(memory):
        np.testing.assert_array_equal(getattr(memory, field.name), getattr(before, field.name))
    np.testing.assert_allclose(memory.seen, [[0.2, 0.195], [0.4, 0.195], [0.6, 0.195]])
    assert memory.travelled == pytest.approx(0.4)
    np.testing.assert_allclose(memory.heading, [0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(memory.placement, [1.0, 0.0], atol=1e-12)
    # moved along the pair only: it is still to resolve
    assert memory.axes.shape == (1, 2) and abs(memory.axes[0, 1]) == pytest.approx(1.0)
    np.testing.assert_array_equal(
        memory.axes, strategy.ambiguous(thin, here.sensor_xy, memory.travelled, memory.seen))


def test_two_ambiguous_pairs_go_diagonal_first_then_along_one_axis():
    strategy = pathgain(opening=0.25)
    axes = np.array([[1.0, 0.0], [0.0, 1.0]])
    moves = np.array([[0.3, 0.0], [0.3 / np.sqrt(2), 0.3 / np.sqrt(2)], [0.0, -0.2]])
    assert np.allclose(strategy.across(moves, axes, 0.0), [0.0, 0.3 / np.sqrt(2), 0.0])
    assert np.allclose(strategy.across(moves, axes, 0.4), [0.3, 0.0, 0.2])
    # one pair: plain distance across it
    assert np.allclose(strategy.across(moves, axes[:1], 0.0), [0.3, 0.3 / np.sqrt(2), 0.0])


def test_the_one_goal_option_pays_the_way_back_too():
    spec = GridSpec((0.0, 0.0), 0.01, (60, 300))
    plate = Plate.rectangle(3.0, 0.6)
    x, y = spec.centers()
    prob = np.full(spec.shape, 0.001)
    prob[(x >= 0.95) & (x <= 1.2)] = 0.5                          # a band 0.55–0.8 m behind A
    prob[np.hypot(x - 1.9, y - 0.3) <= 0.1] = 0.5                # pocket next to A
    cand = np.array([[1.75, 0.3]])
    ctx = PlanningContext(cand, np.array([1.5, 0.3]), prob, spec, plate)
    free = pathgain(top_k=0, cost_to_go=0.0, resolve_limit=0.0, memory=0.0)
    paid = pathgain(top_k=0, cost_to_go=0.6, resolve_limit=0.0, memory=0.0)
    # A's path leaves the band unlabelled, on average ≈ 0.7 m away: J = A/(0.35 + 0.6·0.7)
    ratio = free.scores(ctx)[0] / paid.scores(ctx)[0]
    assert ratio == pytest.approx((0.35 + 0.6 * 0.7) / 0.35, rel=0.05)


def test_seed_0_reaches_80_percent_within_1_15_m():
    # the 1 × 1 square at the centre is left along the long axis (path of the scripted
    # route: c80 1.06 m measured; the planner of 2026-12-13 needed 1.24 m on this seed)
    config = Config().replace(seed=0, **{"explorer.strategy": "pathgain",
                                         "explorer.max_distance": 1.15,
                                         "explorer.start_heading_deg": 45.0})  # as traced
    r = run_exploration(config)
    assert r.coverage[-1] >= 0.8 and r.min_edge_distance_m >= 0.05


def test_side_support_counts_the_echoes_that_touch_each_side():
    # echoes along the diagonal of a 1 × 1 square from the corner: every disk touches the
    # left and bottom sides; only the one at the centre also touches right and top
    square = Plate.rectangle(1.0, 1.0)
    t = np.array([0.2, 0.28, 0.36, 0.44, 0.5])
    echoes = np.column_stack([t, t, t])
    r, theta = square.lines
    normals = np.round(np.column_stack([np.cos(theta), np.sin(theta)]), 6)
    counts = {tuple(n): c for n, c in zip(normals, side_support(square, echoes, 0.02),
                                                      strict=True)}
    assert counts[(-1.0, 0.0)] == 5 and counts[(0.0, -1.0)] == 5
    assert counts[(1.0, 0.0)] == 1 and counts[(0.0, 1.0)] == 1


def test_unheard_sides_are_pushed_out_for_the_gain_during_the_opening():
    square = Plate.rectangle(1.0, 1.0)
    t = np.array([0.2, 0.28, 0.36, 0.44, 0.5])
    diagonal = np.column_stack([t, t, t])
    strategy = pathgain(heard_count=3, optimism=0.4, memory=0.6)
    spec = GridSpec((-0.1, -0.1), 0.02, (60, 60))
    ctx = PlanningContext(np.array([[0.7, 0.5], [0.5, 0.7]]), np.array([0.2, 0.2]),
                          np.full(spec.shape, 0.5), spec, square, echoes=diagonal)
    opening = strategy.recall(ctx)
    assert opening.travelled == 0.0
    assert np.allclose(strategy.optimistic(square, diagonal, opening).bounds,
                       (0.0, 0.0, 1.4, 1.4))
    # three echoes from under the top side (d = 1 − y) make it heard: only the right moves
    up = np.array([[0.5, 0.56, 0.44], [0.5, 0.6, 0.4], [0.5, 0.64, 0.36]])
    pushed = strategy.optimistic(square, np.vstack([diagonal, up]), opening)
    assert np.allclose(pushed.bounds, (0.0, 0.0, 1.4, 1.0))
    replan(strategy, ctx)
    after = strategy.recall(at(ctx, [0.2, 0.8]))                 # after `memory`
    assert after.travelled == pytest.approx(0.6)
    # after it, the sides no echo explains alone move out by alone_optimism: here all four
    # (the diagonal disks touch left and bottom together)
    assert np.allclose(strategy.optimistic(square, diagonal, after).bounds,
                       (-0.2, -0.2, 1.2, 1.2))
    quiet = pathgain(heard_count=3, optimism=0.4, memory=0.6, alone_optimism=0.0)
    replan(quiet, ctx)
    assert quiet.optimistic(square, diagonal, quiet.recall(at(ctx, [0.2, 0.8]))) is square
    assert pathgain(optimism=0.0).optimistic(square, diagonal, opening) is square


def test_alone_support_drops_the_echoes_two_sides_explain():
    square = Plate.rectangle(1.0, 1.0)
    t = np.array([0.2, 0.28, 0.36])
    diagonal = np.column_stack([t, t, t])            # each disk touches left and bottom
    left = np.array([[0.1, 0.5, 0.1], [0.12, 0.4, 0.12], [0.15, 0.6, 0.15]])
    r, theta = square.lines
    normals = [tuple(n) for n in np.round(np.column_stack([np.cos(theta), np.sin(theta)]), 6)]
    both = dict(zip(normals, side_support(square, np.vstack([diagonal, left]), 0.02,
                                          alone=True), strict=True))
    assert both[(-1.0, 0.0)] == 3 and both[(0.0, -1.0)] == 0
    assert sum(both.values()) == 3


def test_a_silent_side_is_pushed_out_after_the_opening():
    # a long plate seen from its left end: the right side's vote is a tenth of the others'
    plate = Plate.rectangle(2.0, 1.0)
    r, theta = plate.lines
    votes = np.column_stack([theta, np.where(np.isclose(np.cos(theta), 1.0), 0.1, 1.0)])
    assert list(silent_sides(plate, votes, 0.25)) == [bool(np.isclose(c, 1.0))
                                                     for c in np.cos(theta)]
    strategy = pathgain(alone_optimism=0.0, far_optimism=1.0, memory=0.0)
    spec = GridSpec((-0.1, -0.1), 0.02, (70, 120))
    ctx = PlanningContext(np.array([[0.7, 0.5]]), np.array([0.5, 0.5]),
                          np.full(spec.shape, 0.5), spec, plate, side_votes=votes)
    memory = strategy.recall(ctx)
    assert np.allclose(strategy.optimistic(plate, None, memory, votes).bounds,
                       (0.0, 0.0, 3.0, 1.0))


def test_the_stopping_rule_ends_when_no_route_gains_enough():
    plate = Plate.rectangle(1.7, 1.0)
    spec = GridSpec((-0.1, -0.1), 0.01, (120, 190))
    cand = np.array([[1.2, 0.5], [0.6, 0.8]])
    x, y = spec.centers()
    labelled = np.where(plate.contains(np.column_stack([x.ravel(), y.ravel()])), 0.0, 0.5)
    done = labelled.reshape(spec.shape)
    open_ = done.copy()
    open_[(x > 1.3) & (y < 0.9) & (y > 0.1)] = 0.5     # 0.04 m² of M̂ still to label
    # every side heard alone by three echoes 0.15 m from it (no side is pushed out)
    k = np.array([0.4, 0.5, 0.6])
    heard = np.vstack([np.column_stack([np.full(3, 0.15), k, np.full(3, 0.15)]),
                       np.column_stack([np.full(3, 1.55), k, np.full(3, 0.15)]),
                       np.column_stack([k + 0.4, np.full(3, 0.15), np.full(3, 0.15)]),
                       np.column_stack([k + 0.4, np.full(3, 0.85), np.full(3, 0.15)])])
    for prob, exhausted in ((done, True), (open_, False), (np.full(spec.shape, 0.5), False)):
        strategy = pathgain(memory=0.0)
        ctx = PlanningContext(cand, np.array([0.8, 0.35]), prob, spec, plate,   # not midway
                              echoes=heard)
        strategy.choose(ctx, np.random.default_rng(0))
        assert strategy.exhausted is exhausted
    assert not pathgain(memory=0.0, stop_share=0.0).exhausted


@pytest.mark.parametrize("heading, expected", [(np.pi / 4, (1, 1)), (-3 * np.pi / 4, (-1, -1)),
                                               (3 * np.pi / 4, (-1, 1))])
def test_the_placement_heading_breaks_the_four_way_tie_at_the_start(heading, expected):
    # one echo at the start: M̂ is the square centred at the sensor, the four diagonals are
    # equal in every respect but the turn away from the heading the robot was set down with
    spec = GridSpec((-0.5, -0.5), 0.01, (140, 140))
    sensor = np.array([0.2, 0.2])
    square = Plate.rectangle(0.4, 0.4)
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    cand = sensor + 0.125 * signs
    prob = np.full(spec.shape, 0.5)
    for seed in range(5):
        ctx = PlanningContext(cand, sensor, prob, spec, square, heading=heading,
                              echoes=np.array([[0.2, 0.2, 0.2]]))
        k = PathGainStrategy().choose(ctx, np.random.default_rng(seed))
        assert tuple(signs[k]) == expected


def test_a_one_axis_resolving_move_asks_for_an_early_replan():
    assert replan_distance(make_strategy("proposed"), 0.2) == 0.2
    strategy = pathgain(opening=0.25, resolve_replan=0.06)
    assert replan_distance(strategy, 0.2) == 0.2                  # nothing chosen yet
    spec = GridSpec((-0.5, -0.5), 0.01, (200, 200))
    square = Plate.rectangle(1.0, 1.0)
    cand = np.array([[0.95, 0.5], [0.5, 0.95], [0.05, 0.5]])
    ctx = PlanningContext(cand, np.array([0.5, 0.5]), np.full(spec.shape, 0.5), spec, square,
                          heading=np.pi / 4, echoes=np.zeros((0, 3)))
    replan(strategy, at(ctx, [0.2, 0.2]))                         # near a corner: no pair
    assert replan_distance(strategy, 0.2) == 0.2
    strategy.choose(ctx, np.random.default_rng(0))                # asked only: no change
    assert replan_distance(strategy, 0.2) == 0.2
    assert strategy.recall(ctx).travelled == pytest.approx(0.3 * np.sqrt(2))  # > opening
    assert len(strategy.recall(ctx).axes) == 2
    replan(strategy, ctx)                                         # a one-axis resolving move
    assert replan_distance(strategy, 0.2) == pytest.approx(0.06)
    replan(strategy, at(ctx, [0.5, 0.4]))
    assert strategy.recall(ctx).travelled == pytest.approx(0.3 * np.sqrt(2) + 0.2)
    replan(strategy, ctx)                                         # past resolve_limit
    assert replan_distance(strategy, 0.2) == 0.2
