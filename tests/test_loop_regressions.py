"""Regressions of the exploration loop on the default plate (seeds found by the benchmark).

- A start 0.2 m from two edges used to set every frontier point aside within 20
  measurements (seed 7 stopped at 7.5 % coverage after 0.29 m).
- A too-long first echo that passed the echo gate widened the echo hull beyond the bottom
  edge for good, and prior seeds 9 and 12 drove the sensor 1.7–1.8 cm off the plate.
- With those fixed, prior seed 12 flip-flopped between edge goals up to the 30 m limit.
- With waves 8 % faster than the model (start echoes 0.185 m for 0.2 m), the safe region at
  the start was a disk of 2.8 cm, no frontier point was Δ-approachable, and seed 10005
  stopped after the three start measurements; seed 10009 set every frontier point aside
  within 11 measurements (5.6 % coverage).
"""

import pytest

from explorer.sim.run import run_exploration
from ugw_slam.core.config import Config


def _run(seed: int, **overrides: object):  # noqa: ANN202
    return run_exploration(Config().replace(seed=seed, **overrides))


def test_a_start_near_two_edges_gets_away() -> None:
    r = _run(7, **{"explorer.max_distance": 1.5})
    assert r.coverage[-1] >= 0.6, (r.coverage[-1], r.stopped_because)
    assert r.stopped_because == "max_distance"


@pytest.mark.parametrize("seed", [10005, 10009])
def test_a_start_with_short_echoes_gets_away(seed: int) -> None:
    r = _run(seed, **{"simulation.velocity_scale": 1.08, "explorer.max_distance": 1.0})
    assert r.coverage[-1] >= 0.4, (r.coverage[-1], r.stopped_because)
    assert r.stopped_because == "max_distance" and r.min_edge_distance_m >= 0.12


def test_a_too_long_echo_does_not_open_the_way_off_the_plate() -> None:
    r = _run(9, **{"explorer.strategy": "prior", "explorer.max_distance": 2.5})
    assert r.min_edge_distance_m >= 0.12, r.min_edge_distance_m
    assert r.stopped_because == "max_distance"


def test_prior_ends_with_no_valid_frontier_not_at_the_distance_limit() -> None:
    r = _run(12, **{"explorer.strategy": "prior"})
    assert r.stopped_because == "no_valid_frontier"
    assert r.distance_m[-1] < 20.0
    assert r.coverage[-1] >= 0.94
    assert r.min_edge_distance_m >= 0.12
