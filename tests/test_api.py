"""The public API of the packages (ugw_slam/__init__.py, explorer/__init__.py): what it
exports, that importing it is cheap, `load_result`, `load_config` and `register`."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import explorer
import ugw_slam
from explorer.engine.result import ExplorationResult
from ugw_slam.core.errors import ConfigError, ResultError
from ugw_slam.core.geometry import Plate
from ugw_slam.core.registry import registry
from ugw_slam.io.results import write_result


@pytest.mark.parametrize("package", [ugw_slam, explorer], ids=lambda m: m.__name__)
def test_every_exported_name_is_its_home_modules_documented_object(package: ModuleType) -> None:
    assert sorted(package.__all__) == sorted(package._HOMES)
    for name in package.__all__:
        home = importlib.import_module(package._HOMES[name])
        assert getattr(package, name) is getattr(home, name)
        assert (getattr(package, name).__doc__ or "").strip(), f"{name} has no docstring"
        assert name in dir(package)
    with pytest.raises(AttributeError, match="has no attribute 'nosuch'"):
        package.nosuch  # noqa: B018


def test_the_api_is_small() -> None:
    assert len(explorer.__all__) + len(ugw_slam.__all__) <= 12


def test_importing_the_packages_imports_nothing_else() -> None:
    code = ("import sys, explorer, ugw_slam; print(sorted(m for m in sys.modules if "
            "m.partition('.')[0] in {'explorer', 'ugw_slam', 'numpy', 'matplotlib'}))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, timeout=60).stdout
    assert out.strip() == "['explorer', 'ugw_slam']"


def _result(slam: bool) -> ExplorationResult:
    plate = Plate.rectangle(1.0, 0.6)
    result = ExplorationResult(
        strategy="closest", grid="inplate", backend="factor-graph" if slam else "ground-truth",
        seed=7, plate_true=plate, plate_estimate=None if slam else plate,
        distance_m=[0.0, 0.1], coverage=[0.2, 0.25], error_coverage=[0.0, 0.01],
        sensor_xy=[[0.2, 0.2], [0.3, 0.2]], echo_m=[0.2, None], min_edge_distance_m=0.19,
        stopped_because="max_distance", steps=2, robot="unicycle", replans=3,
        echoes_rejected=1, unreachable_frontiers=4, start_heading_deg=45.0,
        propagation={"online": {"skipped_because": "a pose backend"}})
    if slam:
        result.trajectory_estimate = [[0.1, 0.2, 0.0], [0.2, 0.2, 0.1]]
        result.trajectory_true = [[0.1, 0.2, 0.0], [0.2, 0.21, 0.1]]
        result.slam = {"ate_raw_m": 0.005, "corner_raw_m": float("inf"), "ate_m": 0.004,
                       "corner_m": float("inf")}
        result.rebuilds, result.reseeds = 2, 1
    return result


@pytest.mark.parametrize("slam", [False, True])
def test_load_result_reads_back_what_explore_writes(tmp_path: Path, slam: bool) -> None:
    result = _result(slam)
    write_result(tmp_path / "result.json", {**result.to_json(), "wall_time_s": 1.5})
    for path in (tmp_path, tmp_path / "result.json", str(tmp_path)):
        loaded = explorer.load_result(path)
        assert loaded.to_json() == result.to_json()
    assert loaded.echo_m == [0.2, None] and loaded.steps == 2
    if slam:
        assert loaded.plate_estimate is None and loaded.slam is not None
        assert loaded.slam["corner_m"] == float("inf") and loaded.rebuilds == 2
    else:
        assert loaded.plate_estimate is not None
        np.testing.assert_allclose(loaded.plate_estimate.corners, result.plate_true.corners)


def test_load_result_reads_a_lab_run_without_truth(tmp_path: Path) -> None:
    data = _result(False).to_json()
    data.update(coverage=None, min_edge_distance_m=None, plate_true={"corners": None})
    data["trace"].update(coverage=None, error_coverage=None)
    (tmp_path / "result.json").write_text(json.dumps(data), encoding="utf-8")
    loaded = explorer.load_result(tmp_path)
    assert loaded.plate_true is None and loaded.coverage == [] and loaded.error_coverage == []
    assert np.isnan(loaded.min_edge_distance_m)


@pytest.mark.parametrize(("text", "message"), [
    (None, "cannot read result.json"),
    ("{", "not a JSON result.json"),
    ("[1, 2]", "holds a JSON object, got list"),
    ('{"strategies": ["proposed"], "runs_per_strategy": 3}', "strategy: missing (not the"),
    ("BAD_TRACE", "trace.distance_m: could not convert string to float: 'x'"),
    ("BAD_PLATE", "plate_true.corners: plate corners: polygon must be convex"),
])
def test_load_result_names_the_file_and_the_key(tmp_path: Path, text: str | None,
                                                 message: str) -> None:
    path = tmp_path / "result.json"
    if text in ("BAD_TRACE", "BAD_PLATE"):
        data = _result(False).to_json()
        if text == "BAD_TRACE":
            data["trace"]["distance_m"] = ["x"]
        else:
            data["plate_true"]["corners"] = [[0, 0], [0, 1], [1, 1], [1, 0]]
        text = json.dumps(data)
    if text is not None:
        path.write_text(text, encoding="utf-8")
    with pytest.raises(ResultError) as info:
        explorer.load_result(tmp_path if text is None else path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)


def test_load_config_reads_a_file_with_overrides(tmp_path: Path) -> None:
    path = tmp_path / "my.toml"
    path.write_text("[explorer]\nalpha = 0.6\n", encoding="utf-8")
    config = ugw_slam.load_config(path, seed=3, **{"plate.width": 1.2})
    assert (config.explorer.alpha, config.seed, config.plate.width) == (0.6, 3, 1.2)
    assert ugw_slam.load_config() == ugw_slam.Config()
    with pytest.raises(ConfigError, match="unknown key 'explorer.alpah'"):
        ugw_slam.load_config(path, **{"explorer.alpah": 0.5})
    path.write_text("[explorer]\nalpha = 7\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=f"{path}: explorer.alpha"):
        ugw_slam.load_config(path)


def test_register_adds_a_component_to_its_roles_registry() -> None:
    strategies = registry("strategy")

    @ugw_slam.register("strategy", "api-test")
    class ApiTest(explorer.Strategy):
        """A strategy of this test."""

        name = "api-test"

        def choose(self, context: explorer.PlanningContext, rng: np.random.Generator) -> int:
            return 0

    try:
        assert strategies.get("api-test").factory is ApiTest
        config = ugw_slam.Config().replace(**{"explorer.strategy": "api-test"})
        assert config.explorer.strategy == "api-test"
        with pytest.raises(ValueError, match="registered already"):
            ugw_slam.register("strategy", "api-test")(ApiTest)
    finally:
        strategies._components.pop("api-test")
    with pytest.raises(ConfigError, match="unknown role 'nosuch'"):
        ugw_slam.register("nosuch", "x")
