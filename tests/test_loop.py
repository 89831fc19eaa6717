"""The exploration loop: stopping conditions, safety, determinism, result schema."""

import numpy as np
import pytest

from explorer.engine.explorer import STOP_MAX_DISTANCE
from explorer.planning.planner import STOP_NO_VALID, blind_range, safety_margin
from explorer.sim.run import build, run_exploration
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.sensing.observation import EchoObservation

#: a small plate and grid so that a whole exploration takes a couple of seconds
SMALL = {"plate.width": 0.8, "plate.height": 0.6, "explorer.start_x": 0.3,
         "explorer.start_y": 0.3}


@pytest.fixture(scope="module")
def full_run():
    return run_exploration(Config().replace(**SMALL))


def test_end_to_end_stops_when_no_valid_frontier_is_left(full_run):
    r = full_run
    assert r.stopped_because == STOP_NO_VALID
    assert r.steps == len(r.coverage) == len(r.distance_m) == len(r.sensor_xy) == len(r.echo_m)
    assert r.coverage[-1] >= 0.80                      # measured 0.856 (seed 0)
    assert max(r.error_coverage) <= 0.01
    assert r.min_edge_distance_m >= 0.12               # stays out of the 12 cm blind zone
    assert 1.0 < r.distance_m[-1] < 6.0                # measured 2.13 m
    assert np.all(np.diff(r.distance_m) >= 0)
    # a measurement every Δ = 2 cm of travel (shorter steps only at a goal)
    assert np.diff(r.distance_m).max() <= 0.02 + 1e-9
    # coverage grows (never by much more than one step's new area)
    assert r.coverage[-1] > r.coverage[0]
    # the detected echoes follow the true nearest-edge distance along the path
    true = r.plate_true.signed_distance(np.array(r.sensor_xy))
    echo = np.array([np.nan if e is None else e for e in r.echo_m])
    assert np.nanpercentile(np.abs(echo - true), 95) < 0.01


def test_result_json_schema(full_run):
    data = full_run.to_json()
    for key in ("strategy", "grid", "backend", "seed", "plate_true", "plate_estimate",
                "trace", "min_edge_distance_m", "distance_m", "coverage", "steps",
                "stopped_because"):
        assert key in data
    assert set(data["trace"]) == {"distance_m", "coverage", "error_coverage", "sensor_xy",
                                  "echo_m"}
    assert len(data["plate_true"]["corners"]) == 4
    est, true = np.array(data["plate_estimate"]["corners"]), np.array(
        data["plate_true"]["corners"])
    gaps = np.hypot(*(est[:, None, :] - true[None, :, :]).transpose(2, 0, 1)).min(axis=0)
    assert gaps.max() < 0.05                          # every true corner found within 5 cm
    assert data["distance_m"] == full_run.distance_m[-1]


def test_max_distance_stops_the_run_and_is_deterministic():
    cfg = Config().replace(**SMALL, **{"explorer.max_distance": 0.3})
    a, b = run_exploration(cfg), run_exploration(cfg)
    assert a.stopped_because == STOP_MAX_DISTANCE
    assert 0.28 <= a.distance_m[-1] <= 0.3 + 1e-9
    assert a.sensor_xy == b.sensor_xy and a.coverage == b.coverage


def test_safety_margin_follows_the_sensing_blind_range():
    cfg = Config()
    # A0 group velocity ≈ 3043 m/s at 100 kHz in 6 mm steel, crosstalk window from 80 µs
    assert blind_range(cfg) == pytest.approx(3043.2 * 80e-6 / 2, rel=1e-3)
    assert safety_margin(cfg) == pytest.approx(blind_range(cfg) + 0.015)
    assert safety_margin(cfg.replace(**{"explorer.safety_margin": 0.2})) == 0.2


def test_contradicting_echo_is_gated():
    run = build(Config().replace(**SMALL))
    assert run.explorer.measure() == ""                 # true echo ≈ 0.3 m at the start
    maps, xy = run.maps, run.localizer.sensor_xy
    assert maps.mapper.count == 1 and maps.rejected == 0
    r = np.linspace(0.005, 2.0, 400)
    far = EchoObservation(r, np.zeros_like(r), np.zeros_like(r), 0.9)
    verdict = maps.add(xy, far)
    assert verdict.mapped is None and verdict.dropped
    assert maps.mapper.observations[-1].first_echo is None and maps.rejected == 1
    near = EchoObservation(r, np.zeros_like(r), np.zeros_like(r), 0.31)
    verdict = maps.add(xy, near)
    assert verdict.mapped == 0.31 and not verdict.dropped and verdict.retracted == 0
    assert maps.mapper.observations[-1].first_echo == 0.31 and maps.rejected == 1


def test_bad_configurations_are_clear_errors():
    with pytest.raises(ConfigError, match="backend.kind"):
        run_exploration(Config().replace(**SMALL, **{"backend.kind": "tracker"}))
    with pytest.raises(ConfigError, match="explorer.start"):
        run_exploration(Config().replace(**{**SMALL, "explorer.start_x": 1.5}))
    with pytest.raises(ConfigError, match="explorer.strategy"):
        run_exploration(Config().replace(**SMALL, **{"explorer.strategy": "greedy"}))


def test_a_retired_grid_key_says_the_grids_grow(tmp_path):
    for section, key in (("explorer", "grid_half_extent"), ("mapping", "grid_margin")):
        path = tmp_path / f"{key}.toml"
        path.write_text(f"[{section}]\n{key} = 3.0\n", encoding="utf-8")
        with pytest.raises(ConfigError, match=rf"{path.name}: {section}\.{key}: no longer a "
                                              r"key \(the grids grow"):
            Config.from_toml(path)


def test_a_measurement_interrupted_inside_the_mapper_leaves_a_rebuildable_log(monkeypatch):
    # Ctrl-C between the gate's decision and the mapper's update: the log holds one more
    # decision than the mapper has measurements; the final rebuild must skip it
    run = build(Config().replace(**SMALL))
    for _ in range(3):
        assert run.explorer.measure() == ""
    maps = run.maps
    at = np.array(maps.mapper.positions)
    r = np.linspace(0.005, 2.0, 400)
    obs = EchoObservation(r, np.zeros_like(r), np.zeros_like(r), 0.3)

    def interrupted(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(maps.mapper, "update", interrupted)
    with pytest.raises(KeyboardInterrupt):
        maps.add(at[-1], obs)
    monkeypatch.undo()
    assert len(maps.log) > len(maps.gated) == 3
    assert maps.rebuild(at + 0.001)
    np.testing.assert_allclose(maps.mapper.positions, at + 0.001)
