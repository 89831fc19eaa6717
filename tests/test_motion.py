"""Safe sensor motion: straight when clear, otherwise a shortest path through safe cells."""

import numpy as np
import pytest

from explorer.planning.motion import (
    approachable,
    path_clear,
    plan_path,
    segment_clear,
)
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.clearance import ClearanceGrid
from ugw_slam.mapping.grid import GridSpec

SPEC = GridSpec((0.0, 0.0), 0.01, (100, 100))
X, Y = SPEC.centers()


def two_disks():
    """Union of two disks joined only near the bottom: an L-shaped, non-convex region."""
    a = np.hypot(X - 0.25, Y - 0.25) <= 0.2
    b = np.hypot(X - 0.6, Y - 0.25) <= 0.2
    c = np.hypot(X - 0.6, Y - 0.62) <= 0.22
    return a | b | c


def test_straight_when_clear():
    safe = two_disks()
    path = plan_path(safe, SPEC, (0.2, 0.2), (0.7, 0.3))
    assert path.reaches_goal and len(path.waypoints) == 2
    assert path.length == pytest.approx(np.hypot(0.5, 0.1))


def test_detour_stays_in_safe_cells_and_is_short():
    safe = two_disks()
    start, goal = (0.25, 0.3), (0.6, 0.75)
    assert not segment_clear(safe, SPEC, start, goal)         # the direct line cuts a corner
    path = plan_path(safe, SPEC, start, goal)
    assert path is not None and path.reaches_goal
    assert path_clear(safe, SPEC, path.waypoints)
    np.testing.assert_allclose(path.waypoints[0], start)
    np.testing.assert_allclose(path.waypoints[-1], goal)
    direct = np.hypot(0.35, 0.45)
    assert direct < path.length < 1.25 * direct


def test_unreachable_goal_ends_at_the_closest_safe_cell():
    safe = np.hypot(X - 0.3, Y - 0.3) <= 0.2
    path = plan_path(safe, SPEC, (0.3, 0.3), (0.9, 0.3))
    assert path is not None and not path.reaches_goal
    assert path_clear(safe, SPEC, path.waypoints)
    assert abs(path.waypoints[-1][0] - 0.5) < 0.03            # at the disk's right rim
    stuck = np.zeros(SPEC.shape, bool)
    stuck[30, 30] = True
    assert plan_path(stuck, SPEC, (0.305, 0.305), (0.9, 0.9)) is None


def test_a_thin_strip_without_coarse_cells_is_searched_on_the_fine_cells():
    """A sensor in a one-cell-wide strip (held at the margin near an edge) that leads round a
    corner to a large region: no 2×2 coarse cell is safe along the strip, the fine search
    still finds the way (factor-graph seed 2 stopped at 50 % coverage without it)."""
    safe = np.hypot(X - 0.7, Y - 0.5) <= 0.2                  # the region, right
    safe[80, 15:56] = True                                    # the strip at y = 0.805 ...
    safe[50:81, 55] = True                                    # ... then down into the region
    start, goal = (0.155, 0.805), (0.95, 0.5)
    assert not segment_clear(safe, SPEC, start, goal)
    path = plan_path(safe, SPEC, start, goal)
    assert path is not None and path_clear(safe, SPEC, path.waypoints)
    assert np.hypot(*(path.waypoints[-1] - np.array(goal))) < 0.06  # at the region's rim


def test_clearance_is_a_lower_bound_of_the_edge_distance():
    plate = Plate.rectangle(0.8, 0.6, 0.0, (0.1, 0.2))
    grid = ClearanceGrid(SPEC)
    rng = np.random.default_rng(0)
    sensors = rng.uniform([0.15, 0.25], [0.85, 0.75], (40, 2))
    sensors = sensors[plate.contains(sensors, margin=0.01)]
    for s in sensors:
        grid.update(s, float(plate.signed_distance(s[None])[0]))
    grid.update((0.5, 0.5), None)                              # no echo: no information
    pts = np.column_stack([X.ravel(), Y.ravel()])
    c = grid.clearance(pts)
    inside = c > 0
    assert inside.sum() > 1000
    # the hull of the echo disks lies on the convex plate: c ≤ true distance everywhere
    assert np.all(c[inside] <= plate.signed_distance(pts[inside]) + 1e-4)
    # and it is tight at the sensors and along the edges the disks touch
    np.testing.assert_allclose(grid.clearance(sensors), plate.signed_distance(sensors),
                               atol=1e-4)
    mask = grid.mask(0.05)
    assert plate.signed_distance(pts[mask.ravel()]).min() >= 0.05 + SPEC.cell / np.sqrt(2) - 1e-3
    np.testing.assert_array_equal(mask.ravel(), c >= 0.05 + SPEC.cell / np.sqrt(2))


def test_overestimated_echo_is_clipped_and_tolerance_shrinks_the_hull():
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    grid.update((0.5, 0.5), 0.3)
    assert grid.upper_bound((0.52, 0.5)) == pytest.approx(0.32)
    grid.update((0.52, 0.5), 0.6)                              # contradicts the first echo
    # second disk clipped to 0.32, both shrunk by 0.02: hull x ∈ [0.22, 0.82], y ∈ [0.2, 0.8]
    assert grid.clearance([[0.52, 0.5]])[0] == pytest.approx(0.30, abs=1e-3)
    assert grid.clearance([[0.5, 0.5]])[0] == pytest.approx(0.28, abs=1e-3)


def test_approachable_points():
    safe = np.hypot(X - 0.3, Y - 0.3) <= 0.2
    pts = np.array([[0.45, 0.3], [0.9, 0.3], [0.3, 0.3]])
    ok = approachable(safe, SPEC, (0.3, 0.3), pts, 0.02)
    np.testing.assert_array_equal(ok, [True, True, False])     # the last is where we stand
    ok = approachable(safe, SPEC, (0.49, 0.3), pts, 0.02)
    np.testing.assert_array_equal(ok, [True, False, True])     # at the rim: (0.9, 0.3) not
