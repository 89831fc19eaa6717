"""The placement heading is an input (plate frame); left out, it is drawn from the seed."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from explorer.cli.main import main
from explorer.cli.options import start_spec, world_overrides
from explorer.sim.world import SimulatedWorld, start_heading_deg
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError


def test_a_heading_left_out_is_drawn_from_the_seed() -> None:
    headings = [start_heading_deg(Config().replace(seed=s)) for s in range(200)]
    assert headings == [start_heading_deg(Config().replace(seed=s)) for s in range(200)]
    assert all(0.0 <= h < 360.0 for h in headings)
    # uniform on the circle: each quadrant holds 50 ± 4σ (σ = √(200·¼·¾) ≈ 6.1) of 200
    counts = np.histogram(headings, bins=4, range=(0.0, 360.0))[0]
    assert np.all(np.abs(counts - 50) <= 25), counts
    assert start_heading_deg(Config().replace(**{"explorer.start_heading_deg": 30.0})) == 30.0


def test_the_drawn_heading_leaves_the_other_streams_alone() -> None:
    a = SimulatedWorld(Config().replace(seed=7))
    b = SimulatedWorld(Config().replace(seed=7, **{"explorer.start_heading_deg": 10.0}))
    assert a.sim_rng.random() == b.sim_rng.random()
    assert a.plan_rng.random() == b.plan_rng.random()
    assert a.start_heading_deg != b.start_heading_deg == 10.0
    assert float(a.robot.pose[2]) == pytest.approx(np.deg2rad(a.start_heading_deg))


def _args(start: str | None, heading: float | None) -> argparse.Namespace:
    return argparse.Namespace(plate=None, start=None if start is None else start_spec(start),
                              heading=heading, grid=None, robot=None, backend=None)


def test_start_takes_an_optional_heading() -> None:
    assert world_overrides(_args("0.3,0.4,90", None)) == {
        "explorer.start_x": 0.3, "explorer.start_y": 0.4, "explorer.start_heading_deg": 90.0}
    assert "explorer.start_heading_deg" not in world_overrides(_args("0.3,0.4", None))
    assert world_overrides(_args("0.3,0.4,90", 90.0))["explorer.start_heading_deg"] == 90.0
    with pytest.raises(ConfigError, match="--heading 10 contradicts the heading 90"):
        world_overrides(_args("0.3,0.4,90", 10.0))
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected X,Y\[,YAW_DEG\]"):
        start_spec("1,2,3,4")


def test_result_json_records_the_heading(tmp_path: Path) -> None:
    cap = tmp_path / "cap.toml"
    cap.write_text("[explorer]\nmax_distance = 0.3\n", encoding="utf-8")
    assert main(["explore", "--config", str(cap), "--seed", "3", "--no-gif",
                 "--out", str(tmp_path / "a")]) == 0
    drawn = json.loads((tmp_path / "a" / "result.json").read_text())["start_heading_deg"]
    assert drawn == pytest.approx(start_heading_deg(Config().replace(seed=3)))
    assert main(["explore", "--config", str(cap), "--start", "0.2,0.2,120", "--no-gif",
                 "--out", str(tmp_path / "b")]) == 0
    assert json.loads((tmp_path / "b" / "result.json").read_text())["start_heading_deg"] == 120
