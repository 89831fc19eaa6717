"""Configuration: Table 3.1 defaults, TOML round trip, and clear errors."""

import pytest

from ugw_slam.core.config import Config, MappingConfig
from ugw_slam.core.errors import ConfigError


def test_defaults_are_table_3_1_simulation_column():
    c = Config()
    assert (c.mapping.beta, c.explorer.alpha, c.mapping.delta) == (0.2, 0.7, 0.2)
    assert (c.explorer.s_exp, c.explorer.rho, c.mapping.sigma) == (0.20, 0.15, 0.02)
    assert c.mapping.cell_size == 0.01
    assert c.sensing.prominence_percentile == 80.0
    assert (c.plate.width, c.plate.height, c.plate.thickness) == (1.7, 1.0, 0.006)
    assert (c.signal.center_frequency, c.signal.cycles, c.signal.sampling_rate) == (
        100e3, 2, 1.25e6)


def test_toml_round_trip(tmp_path):
    c = Config().replace(**{"explorer.alpha": 0.5, "mapping.sigma": 0.04}, seed=7)
    path = tmp_path / "config.toml"
    c.write(path)
    assert Config.from_toml(path) == c


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[mapping]\nbeta = 0.7\n", "mapping.beta: must be < 0.5"),
        ("[mapping]\nbogus = 1\n", "mapping.bogus: unknown key"),
        ("[explorer]\nalpha = 'high'\n", "explorer.alpha: expected float"),
        ("[nope]\n", "unknown section or key 'nope'"),
        ("[robot]\nkind = 'tank'\n", "robot.kind: must be one of particle, unicycle"),
        ("seed = -3\n", "seed: must be >= 0"),
        ("[signal]\ncycles = 2.5\n", "signal.cycles: expected int"),
        ("[mapping\n", "not valid TOML"),
        ("mapping = 3\n", "[mapping] must be a table"),
    ],
)
def test_bad_toml_names_file_and_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        Config.from_toml(path)
    assert needle in str(err.value)
    assert "bad.toml" in str(err.value)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        Config.from_toml(tmp_path / "absent.toml")


def test_section_validates_on_construction():
    with pytest.raises(ConfigError, match="mapping.cell_size"):
        MappingConfig(cell_size=-1.0)
    with pytest.raises(ConfigError, match="must be finite"):
        MappingConfig(sigma=float("nan"))


def test_replace_rejects_unknown_key():
    with pytest.raises(ConfigError, match="unknown key"):
        Config().replace(**{"mapping.nonsense": 1})
