"""Bad input to the mapping layer raises a clear ugw_slam error naming the culprit."""

from __future__ import annotations

import numpy as np
import pytest
from mapping_synth import R_GRID, lawnmower_world, synthetic_observation

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError, SignalError, UgwError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.sensing.observation import EchoObservation

SPEC = GridSpec.around((0.0, 0.0), 1.0, 0.01)
GOOD = EchoObservation(R_GRID, np.zeros(R_GRID.size), np.full(R_GRID.size, 0.1), 0.3)


@pytest.fixture(params=["occupancy", "inplate"])
def mapper(request: pytest.FixtureRequest) -> PlateMapper:
    return PlateMapper(Config(), SPEC, request.param)


def obs(**kw: object) -> EchoObservation:
    fields = {"r_grid": GOOD.r_grid, "correlation": GOOD.correlation,
              "envelope": GOOD.envelope, "first_echo": GOOD.first_echo} | kw
    return EchoObservation(**fields)  # type: ignore[arg-type]


@pytest.mark.parametrize("xy, err, match", [
    ((50.0, 0.0), GeometryError, "the maps would grow past 40 m"),
    ((np.nan, 0.0), GeometryError, "NaN"),
    ((0.0, 0.0, 0.0), GeometryError, r"shape \(2,\)"),
    ([[0.0, 0.0]], GeometryError, r"shape \(2,\)"),
])
def test_bad_positions(mapper: PlateMapper, xy: object, err: type, match: str) -> None:
    with pytest.raises(err, match=match):
        mapper.update(xy, GOOD)
    assert mapper.count == 0 and mapper.estimate() is None  # nothing was half-applied


@pytest.mark.parametrize("bad, match", [
    (obs(first_echo=-0.1), "first_echo"),
    (obs(first_echo=float("nan")), "first_echo"),
    (obs(envelope=np.full(R_GRID.size, np.nan)), "NaN"),
    (obs(envelope=np.ones(7)), "shape"),
    (obs(r_grid=R_GRID[::-1].copy()), "increasing"),
])
def test_bad_observations(mapper: PlateMapper, bad: EchoObservation, match: str) -> None:
    with pytest.raises(SignalError, match=match):
        mapper.update((0.0, 0.0), bad)
    assert mapper.count == 0
    assert np.all(mapper.radius == np.inf)


def test_errors_are_value_errors_and_ugw_errors(mapper: PlateMapper) -> None:
    with pytest.raises(ValueError):
        mapper.update((0.0, 0.0), obs(first_echo=-1.0))
    with pytest.raises(UgwError):
        mapper.update((90.0, 9.0), GOOD)   # the maps cannot grow to it
    with pytest.raises(SignalError, match="EchoObservation"):
        mapper.update((0.0, 0.0), object())  # type: ignore[arg-type]


def test_unknown_grid_kind() -> None:
    with pytest.raises(GeometryError, match="grid kind 'octree'"):
        PlateMapper(Config(), SPEC, "octree")


def test_rebuild_checks_shapes_then_replays(mapper: PlateMapper) -> None:
    with pytest.raises(GeometryError, match="2 positions but 1"):
        mapper.rebuild(np.zeros((2, 2)), [GOOD])
    with pytest.raises(GeometryError, match="measurement 1"):
        mapper.rebuild(np.array([[0.0, 0.0], [60.0, 0.0]]), [GOOD, GOOD])
    plate = Plate.rectangle(1.0, 0.8, 0.1, (-0.5, -0.4))
    pts = lawnmower_world(1.0, 0.8, np.rad2deg(0.1), (-0.5, -0.4), step=0.15, lane=0.2)
    rng = np.random.default_rng(0)
    observations = [synthetic_observation(plate, p, rng) for p in pts]
    for p, o in zip(pts, observations, strict=True):
        mapper.update(p, o)
    est = mapper.estimate()
    prob, radius = mapper.probability.copy(), mapper.radius.copy()
    mapper.rebuild(pts, observations)  # same poses: same state
    np.testing.assert_allclose(mapper.probability, prob, atol=1e-6)
    np.testing.assert_array_equal(mapper.radius, radius)
    np.testing.assert_allclose(mapper.estimate().r, est.r, atol=1e-9)
    shift = np.array([0.03, -0.02])  # revised poses: the estimate moves with them
    mapper.rebuild(pts + shift, observations)
    moved = mapper.estimate()
    n = np.stack([np.cos(moved.theta), np.sin(moved.theta)], axis=1)
    np.testing.assert_allclose(moved.r, est.r + n @ shift, atol=2e-3)
    assert mapper.count == len(pts)
