"""Each strategy's choice on a small constructed case."""

import numpy as np
import pytest

from explorer.planning.strategies import (
    STRATEGIES,
    PlanningContext,
    Strategy,
    make_strategy,
    utilities,
)
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec

SPEC = GridSpec((0.0, 0.0), 0.01, (100, 200))
PROB = np.full(SPEC.shape, 0.5)                     # everything unknown: gain = disk area
# three candidates: near the sensor but close to an edge; far and central; mid-way
CANDIDATES = np.array([[0.255, 0.105], [1.005, 0.505], [0.605, 0.305]])
SENSOR = np.array([0.2, 0.2])
TRUE = Plate.rectangle(2.0, 1.0)


def alpha(value):
    return Config().replace(**{"explorer.alpha": value})


def context(estimate):
    return PlanningContext(CANDIDATES, SENSOR, PROB, SPEC, estimate)


def test_registry_and_factory():
    assert set(STRATEGIES.names()) == {"proposed", "closest", "random", "prior", "pathgain"}
    for name in STRATEGIES.names():
        s = make_strategy(name, alpha(0.4), prior=TRUE)
        assert isinstance(s, Strategy) and s.name == name
    assert make_strategy("proposed", alpha(0.4)).alpha == 0.4
    assert make_strategy("prior", alpha(0.4), prior=TRUE).alpha == 0.4
    assert make_strategy("pathgain", alpha(0.4)).alpha == 0.4
    assert make_strategy("proposed").multi_step and not make_strategy("closest").multi_step
    with pytest.raises(ConfigError, match="explorer.strategy"):
        make_strategy("greedy")


def test_closest_picks_the_closest():
    rng = np.random.default_rng(0)
    assert make_strategy("closest").choose(context(None), rng) == 0


def test_random_is_seeded_and_covers_all():
    s = make_strategy("random")
    picks = [s.choose(context(None), np.random.default_rng(k)) for k in range(30)]
    assert set(picks) == {0, 1, 2}
    assert picks == [s.choose(context(None), np.random.default_rng(k)) for k in range(30)]


def test_proposed_trades_distance_for_gain():
    # with the true plate as estimate: radii 0.105, 0.495, 0.305 → gains ∝ r²
    low_alpha = make_strategy("proposed", alpha(0.2))
    high_alpha = make_strategy("proposed", alpha(0.95))
    rng = np.random.default_rng(0)
    assert low_alpha.choose(context(TRUE), rng) == 1          # the rich far point
    assert high_alpha.choose(context(TRUE), rng) == 0         # the near point
    u = utilities(context(TRUE), TRUE, 0.2)
    assert u[1] == pytest.approx(0.8) and u[0] == pytest.approx(0.2)


def test_prior_uses_its_prior_map_not_the_estimate():
    # a wrong estimate that makes the central point look poor (close to its edge); the
    # prior map is the true plate
    wrong = Plate.rectangle(1.05, 0.55)
    cfg = alpha(0.2)
    rng = np.random.default_rng(0)
    assert make_strategy("proposed", cfg).choose(context(wrong), rng) == 2
    assert make_strategy("prior", cfg, prior=TRUE).choose(context(wrong), rng) == 1
    with pytest.raises(ConfigError, match="prior"):
        make_strategy("prior", cfg)
