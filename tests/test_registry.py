"""Registries: one per role, filled by a decorator; config names, component tables and CLI
choices read from them."""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ugw_slam.core.registry as registry_module
from explorer.cli.main import build_parser
from explorer.cli.options import check_registered
from ugw_slam.core.config import Config, RobotConfig
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.registry import ROLE_HOMES, Registry, registry
from ugw_slam.core.validation import _num, validate

# -- the generic mechanism, on throwaway registries ------------------------------------------


@dataclass(frozen=True)
class Knobs:
    """Parameters of a test component."""

    gain: float = _num(0.5, 0.0, 1.0)
    count: int = 3
    label: str = "a"
    limit: float | None = None


@pytest.fixture
def reg() -> Iterator[Registry[Any]]:
    """A registry of a throwaway role (removed afterwards)."""
    r: Registry[Any] = Registry("test-role", "testing.kind")
    yield r
    registry_module._REGISTRIES.pop("test-role")


@contextmanager
def extra_component(role: str, name: str, params: type | None = None) -> Iterator[None]:
    """Register a component `name` for `role` for the duration of the block."""
    r = registry(role)
    r.register(name, params=params)(lambda *a, **k: None)
    try:
        yield
    finally:
        r._components.pop(name)


def test_register_keeps_order_factory_and_summary(reg: Registry[Any]) -> None:
    @reg.register("first", params=Knobs)
    class First:
        """The first one.

        More text."""

    @reg.register("second")
    def second() -> str:
        return "built"

    assert reg.names() == ("first", "second") and list(reg) == ["first", "second"]
    assert len(reg) == 2 and "first" in reg and "third" not in reg
    assert reg.get("first").factory is First and reg.get("first").summary == "The first one."
    assert reg.get("second").factory() == "built" and reg.get("second").params is None
    with pytest.raises(ValueError, match="registered already"):
        reg.register("first")(First)
    with pytest.raises(TypeError, match="must be a dataclass"):
        reg.register("bad", params=dict)
    with pytest.raises(ValueError, match="exists already"):
        Registry("test-role", "testing.kind")


def test_unknown_name_names_the_selector_and_the_known_names(reg: Registry[Any]) -> None:
    reg.register("a")(object)
    reg.register("b")(object)
    with pytest.raises(ConfigError) as info:
        reg.get("zz")
    assert str(info.value) == "testing.kind: unknown test-role 'zz' (known: a, b)"
    with pytest.raises(ConfigError, match="unknown role 'nosuch' \\(known: strategy, "):
        registry("nosuch")


def test_parameters_defaults_table_and_errors(reg: Registry[Any]) -> None:
    reg.register("k", params=Knobs)(object)
    reg.register("plain")(object)
    assert reg.parameters("k") == Knobs()
    assert reg.parameters("k", {"gain": 1, "count": 7}) == Knobs(gain=1, count=7)
    assert reg.parameters("plain") is None and reg.parameters("plain", {}) is None
    cases = [
        ({"gian": 0.1}, "f.toml: test-role.k.gian: unknown key (did you mean gain?)"),
        ({"zzz": 0.1}, "f.toml: test-role.k.zzz: unknown key (known: gain, count, label, limit)"),
        ({"gain": "high"}, "f.toml: test-role.k.gain: expected float, got 'high' (str)"),
        ({"gain": 1.5}, "f.toml: test-role.k.gain: must be <= 1, got 1.5"),
        ({"count": 2.5}, "f.toml: test-role.k.count: expected int, got 2.5 (float)"),
        ({"count": True}, "f.toml: test-role.k.count: expected int, got True (bool)"),
        ({"label": 3}, "f.toml: test-role.k.label: expected str, got 3 (int)"),
        ({"limit": float("nan")}, "f.toml: test-role.k.limit: must be finite, got nan"),
    ]
    for table, message in cases:
        with pytest.raises(ConfigError) as info:
            reg.parameters("k", table, "f.toml")
        assert str(info.value) == message
    with pytest.raises(ConfigError) as info:
        reg.parameters("plain", {"x": 1}, source=None)
    assert str(info.value) == "test-role.plain.x: unknown key (test-role 'plain' takes no " \
                              "parameters)"


def test_validation_imports_neither_config_nor_registry() -> None:
    code = ("import sys, ugw_slam.core.validation; "
            "bad = [m for m in ('ugw_slam.core.config', 'ugw_slam.core.registry') "
            "if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_validate_checks_registered_names_through_the_callback() -> None:
    @dataclass(frozen=True)
    class Section:
        kind: str = dataclasses.field(default="a", metadata={"role": "r"})

    validate(Section("zz"), "sec")                         # no callback: unchecked
    validate(Section("b"), "sec", lambda role: ("a", "b"))
    with pytest.raises(ConfigError, match="^sec.kind: must be one of a, b; got 'zz'$"):
        validate(Section("zz"), "sec", lambda role: ("a", "b"))


# -- the registries of the code base ----------------------------------------------------------


def test_every_role_has_its_registry_with_the_built_in_names() -> None:
    from explorer.sim.robot import ROBOT_REGISTRY
    from ugw_slam.estimation import BACKENDS
    from ugw_slam.mapping.mapper import GRID_KINDS
    from ugw_slam.sensing.pipeline import DETECTORS

    assert {role: registry(role).names() for role in ROLE_HOMES if role != "strategy"} == {
        "backend": ("ground-truth", "dead-reckoning", "factor-graph", "ekf"),
        "detector": ("pursuit", "prominence"),
        "grid": ("occupancy", "inplate"),
        "robot": ("particle", "unicycle"),
        "acquisition": ("simulated", "nidaq"),
        "pose_source": ("simulated", "aruco", "bag"),
    }
    assert BACKENDS == registry("backend").names() and DETECTORS == ("pursuit", "prominence")
    assert GRID_KINDS == ("occupancy", "inplate") and registry("robot") is ROBOT_REGISTRY
    assert {"proposed", "prior", "closest", "random", "pathgain"} <= set(
        registry("strategy").names())


def test_factories_build_the_named_components() -> None:
    from explorer.sim.robot import ParticleRobot, UnicycleRobot, make_robot
    from ugw_slam.estimation import make_backend
    from ugw_slam.io.adapters.nidaq import NidaqAcquisition, NidaqSettings
    from ugw_slam.io.adapters.simulated import SimulatedAcquisition, SimulatedPoseSource
    from ugw_slam.mapping.grid import GridSpec
    from ugw_slam.mapping.inplate import InPlateGrid
    from ugw_slam.mapping.mapper import PlateMapper

    cfg = Config()
    for kind in registry("backend").names():
        assert make_backend(cfg, (0.0, 0.0, 0.0), kind).name == kind
    with pytest.raises(ConfigError) as info:
        make_backend(cfg, kind="slam")
    assert str(info.value) == ("backend.kind: unknown backend 'slam' (known: ground-truth, "
                               "dead-reckoning, factor-graph, ekf)")
    assert isinstance(make_robot(RobotConfig(kind="particle"), (0.2, 0.2)), ParticleRobot)
    robot = make_robot(RobotConfig(kind="unicycle"), (0.2, 0.2), yaw=0.5)
    assert isinstance(robot, UnicycleRobot)
    np.testing.assert_allclose(robot.sensor_xy, [0.2, 0.2], atol=1e-12)
    spec = GridSpec.around((0.5, 0.5), 0.3, 0.01)
    mapper = PlateMapper(cfg.replace(**{"explorer.grid": "inplate"}), spec, "inplate")
    assert isinstance(mapper.grid, InPlateGrid)
    assert registry("acquisition").get("simulated").factory is SimulatedAcquisition
    assert registry("acquisition").get("nidaq").factory is NidaqAcquisition
    assert registry("acquisition").get("nidaq").params is NidaqSettings
    assert registry("pose_source").get("simulated").factory is SimulatedPoseSource


def test_detector_factory_and_unknown_detector() -> None:
    from ugw_slam.sensing.detectors import ProminenceDetector, PursuitDetector
    from ugw_slam.sensing.pipeline import SensingPipeline

    cfg = Config()
    assert isinstance(SensingPipeline.from_config(cfg).detector, PursuitDetector)
    pipe = SensingPipeline.from_config(cfg, detector="prominence")
    assert isinstance(pipe.detector, ProminenceDetector) and pipe.detector.percentile == 80.0
    with pytest.raises(ConfigError, match="^sensing.detector: unknown detector 'guess' "
                                          r"\(known: pursuit, prominence\)$"):
        SensingPipeline.from_config(cfg, detector="guess")


def test_config_names_are_checked_against_the_registries() -> None:
    cases = [
        ({"explorer.strategy": "bogus"}, "explorer.strategy: must be one of proposed, "),
        ({"explorer.grid": "hex"}, "explorer.grid: must be one of occupancy, inplate; got 'hex'"),
        ({"backend.kind": "slam"}, "backend.kind: must be one of ground-truth, dead-reckoning, "
                                   "factor-graph, ekf; got 'slam'"),
        ({"robot.kind": "tank"}, "robot.kind: must be one of particle, unicycle; got 'tank'"),
        ({"sensing.detector": "x"}, "sensing.detector: must be one of pursuit, prominence; "
                                    "got 'x'"),
    ]
    for change, message in cases:
        with pytest.raises(ConfigError) as info:
            Config().replace(**change)
        assert message in str(info.value) and "\n" not in str(info.value)
    # a newly registered component is a valid name at once
    with extra_component("grid", "hexagonal"):
        assert Config().replace(**{"explorer.grid": "hexagonal"}).explorer.grid == "hexagonal"
    with pytest.raises(ConfigError, match="explorer.grid"):
        Config().replace(**{"explorer.grid": "hexagonal"})


def test_lab_roles_read_the_registries() -> None:
    from ugw_slam.io.adapters.lab import LabSettings

    with pytest.raises(ConfigError, match="^lab.acquisition: must be one of simulated, nidaq; "
                                          "got 'scope'$"):
        LabSettings(acquisition="scope")
    with extra_component("acquisition", "scope"):
        lab = LabSettings.from_dict({"lab": {"acquisition": "scope", "scope": {"gain": 2}}})
        assert lab.acquisition == "scope" and lab.tables["scope"] == {"gain": 2}
    with pytest.raises(ConfigError, match=r"lab.simulated: unknown key or not a table \(known: "
                                          "acquisition, pose, robot, nidaq, aruco, bag, manual"):
        LabSettings.from_dict({"lab": {"simulated": {}}})


# -- component tables in the configuration ------------------------------------------------------


@dataclass(frozen=True)
class DetectorKnobs:
    """Parameters of a test detector."""

    width: float = _num(0.02, 0.0, 1.0, lo_open=True)
    taps: int = 4


def _load(tmp_path: Path, text: str) -> Config:
    path = tmp_path / "c.toml"
    path.write_text(text, encoding="utf-8")
    return Config.from_toml(path)


def _error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'c.toml'}: ") and "\n" not in message, message
    return message


def test_component_tables_top_level_and_inside_a_section(tmp_path: Path) -> None:
    with extra_component("detector", "test-det", DetectorKnobs), \
            extra_component("backend", "test-be", DetectorKnobs):
        cfg = _load(tmp_path, "[detector.test-det]\nwidth = 0.05\n"
                              "[backend]\nkind = 'ekf'\n[backend.test-be]\ntaps = 9\n")
        assert cfg.backend.kind == "ekf"
        assert cfg.component("detector", "test-det") == DetectorKnobs(width=0.05)
        assert cfg.component("backend", "test-be") == DetectorKnobs(taps=9)
        assert cfg.component("detector", "pursuit") is None
        assert cfg.components == {"detector": {"test-det": {"width": 0.05}},
                                  "backend": {"test-be": {"taps": 9}}}
        # the default values need no table: a table of defaults is equal to none
        assert _load(tmp_path, "[detector.test-det]\ntaps = 4\n") == Config()
        for text, message in [
            ("[detector.test-det]\nwdth = 1.0\n",
             "detector.test-det.wdth: unknown key (did you mean width?)"),
            ("[detector.test-det]\nwidth = 'wide'\n",
             "detector.test-det.width: expected float, got 'wide' (str)"),
            ("[detector.test-det]\nwidth = 0.0\n", "detector.test-det.width: must be > 0"),
            ("[backend.test-be]\ntaps = 1.5\n", "backend.test-be.taps: expected int"),
            ("[detector.nosuch]\n",
             "detector.nosuch: unknown detector (known: pursuit, prominence, test-det)"),
            ("[backend.nosuch]\nx = 1\n", "backend.nosuch: unknown backend (known: "),
            ("detector = 3\n", "detector: must be a table of [detector.<name>] tables"),
            ("[detector]\npursuit = 3\n", "detector.pursuit: must be a [detector.pursuit] table"),
            ("[detector.pursuit]\nx = 1\n",
             "detector.pursuit.x: unknown key (detector 'pursuit' takes no parameters)"),
            ("[backend]\nbogus = 1\n", "backend.bogus: unknown key"),
        ]:
            assert message in _error(tmp_path, text), text


def test_round_trip_writes_the_selected_components_full_table(tmp_path: Path) -> None:
    with extra_component("detector", "test-det", DetectorKnobs):
        cfg = Config().replace(**{"sensing.detector": "test-det"})
        data = cfg.to_dict()
        assert data["detector"] == {"test-det": {"width": 0.02, "taps": 4}}
        cfg.write(tmp_path / "c.toml")
        assert Config.from_toml(tmp_path / "c.toml") == cfg
        tuned = cfg.replace(**{"detector.test-det.taps": 6})
        assert tuned != cfg and tuned.component("detector").taps == 6
        tuned.write(tmp_path / "c.toml")
        back = Config.from_toml(tmp_path / "c.toml")
        assert back == tuned and hash(back) == hash(tuned)
        assert pickle.loads(pickle.dumps(tuned)) == tuned
        assert dataclasses.replace(tuned, seed=3).components == tuned.components
        # a table given for a component that is not selected is written too
        other = Config().replace(**{"detector.test-det": {"width": 0.5}})
        assert other.to_dict()["detector"] == {"test-det": {"width": 0.5, "taps": 4}}
        assert Config.from_dict(other.to_dict()) == other
    assert "detector" not in Config().to_dict()
    assert [f.name for f in dataclasses.fields(Config)][-1] == "seed"  # sections + seed only


def test_replace_with_component_keys() -> None:
    with extra_component("detector", "test-det", DetectorKnobs):
        cfg = Config().replace(**{"detector.test-det.width": 0.3})
        assert cfg.components == {"detector": {"test-det": {"width": 0.3}}}
        assert cfg.replace(**{"detector.test-det": {"taps": 2}}).components == {
            "detector": {"test-det": {"taps": 2}}}
        assert cfg.replace(components=None) == Config()
        for change, message in [
            ({"detector.test-det.nope": 1}, "detector.test-det.nope: unknown key"),
            ({"detector.test-det.width": -1.0}, "detector.test-det.width: must be > 0"),
            ({"detector.test-det": 3}, "detector.test-det: must be a [detector.test-det] table"),
            ({"detector.nosuch.x": 1}, "detector.nosuch: unknown detector"),
            ({"backend.nope": 1}, "unknown key 'backend.nope'"),
        ]:
            with pytest.raises(ConfigError) as info:
                cfg.replace(**change)
            assert message in str(info.value), change


# -- the strategy registry (explorer.planning) --------------------------------------------------


def test_unknown_key_in_strategy_table_names_file_and_key(tmp_path: Path) -> None:
    message = _error(tmp_path, "[explorer]\nstrategy = 'pathgain'\n"
                               "[strategy.pathgain]\ntop_kk = 4\n")
    assert message.startswith(f"{tmp_path / 'c.toml'}: strategy.pathgain.top_kk: unknown key")
    assert "top_k" in message
    wrong = _error(tmp_path, "[strategy.pathgain]\ntop_k = 'four'\n")
    assert f"{tmp_path / 'c.toml'}: strategy.pathgain.top_k: expected int" in wrong
    assert "strategy.nosuch: unknown strategy (known: proposed, " in _error(
        tmp_path, "[strategy.nosuch]\n")


def test_strategy_table_round_trip_and_replace(tmp_path: Path) -> None:
    params_cls = registry("strategy").get("pathgain").params
    cfg = Config().replace(**{"explorer.strategy": "pathgain"})
    table = cfg.to_dict()["strategy"]["pathgain"]
    defaults = {k: v for k, v in dataclasses.asdict(params_cls()).items() if v is not None}
    assert table == defaults and len(table) >= 20     # every parameter, its effective value
    cfg.write(tmp_path / "config.toml")
    assert "[strategy.pathgain]" in (tmp_path / "config.toml").read_text()
    assert Config.from_toml(tmp_path / "config.toml") == cfg
    tuned = cfg.replace(**{"strategy.pathgain.top_k": 4})
    assert tuned.component("strategy", "pathgain").top_k == 4
    assert tuned.component("strategy").top_k == 4 and tuned != cfg
    tuned.write(tmp_path / "config.toml")
    assert Config.from_toml(tmp_path / "config.toml") == tuned
    assert "strategy" not in Config().to_dict()   # proposed has no parameters


# -- command line -------------------------------------------------------------------------------


def _subparser_help(command: str) -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sub.choices[command].format_help()  # type: ignore[union-attr]


def test_cli_choices_come_from_the_registries() -> None:
    explore = " ".join(_subparser_help("explore").split())
    for role in ("strategy", "grid", "robot", "backend"):
        assert "{" + ",".join(registry(role).names()) + "}" in explore, role
    assert "pathgain" in explore
    assert "{" + ",".join(registry("strategy").names()) + "}" in " ".join(
        _subparser_help("live").split())
    assert "{pursuit,prominence}" in _subparser_help("echo")
    assert "{" + ",".join(registry("backend").names()) + "}" in " ".join(
        _subparser_help("process").split())
    assert ", ".join(registry("strategy").names()) in " ".join(
        _subparser_help("benchmark").split())
    parser = build_parser()
    for argv in (["explore", "--strategy", "pathgain"], ["live", "--strategy", "pathgain"]):
        assert parser.parse_args(argv).strategy == "pathgain"
    with extra_component("grid", "hexagonal"):
        assert "hexagonal" in _subparser_help("explore")


def test_strategy_lists_are_validated() -> None:
    check_registered("--strategies", ["proposed", "pathgain"], "strategy")
    with pytest.raises(ConfigError, match="^--strategies: unknown bogus, nope "
                                          r"\(known: proposed, "):
        check_registered("--strategies", ["proposed", "bogus", "nope"], "strategy")


def test_ugw_explore_help_lists_the_registered_strategies() -> None:
    r = subprocess.run([sys.executable, "-m", "explorer.cli.main", "explore", "--help"],
                       capture_output=True, text=True, check=True)
    assert "{" + ",".join(registry("strategy").names()) + "}" in " ".join(r.stdout.split())


# -- result files -------------------------------------------------------------------------------


def test_write_json_lives_outside_the_cli(tmp_path: Path) -> None:
    from ugw_slam.io.results import write_json

    write_json(tmp_path / "r.json", {"a": np.float64(1.5), "b": np.arange(2), "c": float("nan"),
                                     "d": (1, np.int64(2))})
    assert (tmp_path / "r.json").read_text() == (
        '{\n "a": 1.5,\n "b": [\n  0,\n  1\n ],\n "c": null,\n "d": [\n  1,\n  2\n ]\n}\n')
    code = ("import sys, explorer.experiments.benchmark; "
            "bad = [m for m in sys.modules if m.startswith('explorer.cli')]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
