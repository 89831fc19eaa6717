"""Bad configuration files, signals and geometry arguments: each gets a one-line project error
naming the file, key or value (ConfigError, SignalError, GeometryError), never a library
traceback or a silent wrong answer. Property tests are derandomised (fixed examples)."""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from corpus import CONFIGS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ugw_slam.core import geometry
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, GeometryError, SignalError
from ugw_slam.sensing.pipeline import SensingPipeline
from ugw_slam.simulation.simulator import PulseEchoSimulator

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

# -- configuration ---------------------------------------------------------------------------

FIELDS = [(s.name, f, typing.get_type_hints(s.default_factory)[f.name])  # type: ignore[arg-type]
          for s in dataclasses.fields(Config) if s.name != "seed"
          for f in dataclasses.fields(s.default_factory)]  # type: ignore[arg-type]
NUMERIC = [(sec, f, t) for sec, f, t in FIELDS if "lo" in f.metadata]
BOUNDED = [(sec, f, t) for sec, f, t in NUMERIC if f.metadata["hi"] is not None]
FLOATS = [(sec, f, t) for sec, f, t in NUMERIC if float in typing.get_args(t) or t is float]


def _load(tmp_path: Path, data: dict | bytes) -> Config:
    path = tmp_path / "c.toml"
    path.write_bytes(data if isinstance(data, bytes) else tomli_w.dumps(data).encode())
    return Config.from_toml(path)


def _error(tmp_path: Path, data: dict | bytes) -> str:
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, data)
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 'c.toml'}: ") and "\n" not in text, text
    assert len(text) < 800, text
    return text


@pytest.mark.parametrize(("name", "content", "message"), CONFIGS, ids=[c[0] for c in CONFIGS])
def test_config_corpus(tmp_path: Path, name: str, content: bytes, message: str) -> None:
    assert message in _error(tmp_path, content)


def _wrong_type(annotation: object) -> st.SearchStrategy:
    """TOML values that are not of the field's type (int is fine for float fields)."""
    args = typing.get_args(annotation) or (annotation,)
    pool = [st.text(max_size=8), st.lists(st.integers(), max_size=2),
            st.dictionaries(st.sampled_from("ab"), st.integers(), min_size=1, max_size=1),
            st.dates()]
    if bool not in args:
        pool.append(st.booleans())
    if float not in args and int not in args and bool not in args:
        pool.append(st.floats(allow_nan=False))
    if int in args and float not in args:
        pool.append(st.floats(allow_nan=False, allow_infinity=False).filter(
            lambda v: v != int(v)))
    return st.one_of(pool)


@SETTINGS
@given(st.data())
def test_wrong_type_names_the_key(tmp_path: Path, data: st.DataObject) -> None:
    sec, f, annotation = data.draw(st.sampled_from(FIELDS))
    if annotation is str and "choices" not in f.metadata:
        value = data.draw(st.one_of(st.integers(), st.booleans(), st.lists(st.text(), max_size=2)))
    else:
        value = data.draw(_wrong_type(annotation))
    text = _error(tmp_path, {sec: {f.name: value}})
    assert f"{sec}.{f.name}" in text


@SETTINGS
@given(st.data())
def test_out_of_range_names_the_key_and_bound(tmp_path: Path, data: st.DataObject) -> None:
    sec, f, _ = data.draw(st.sampled_from(BOUNDED))
    lo, hi = f.metadata["lo"], f.metadata["hi"]
    span = max(hi - (lo if lo is not None else -hi), 1.0)
    above = data.draw(st.floats(hi, hi + 10 * span, exclude_min=not f.metadata["hi_open"]))
    if isinstance(f.default, int) and not isinstance(f.default, bool):
        above = math.floor(above) + 1
    text = _error(tmp_path, {sec: {f.name: above}})
    assert f"{sec}.{f.name}: must be <" in text


@SETTINGS
@given(st.data())
def test_any_value_loads_or_names_the_key(tmp_path: Path, data: st.DataObject) -> None:
    """Random numbers for numeric fields: either a valid config that round-trips, or an
    error naming the key (a cross-field rule may name its partner too)."""
    sec, f, _ = data.draw(st.sampled_from(NUMERIC))
    value = data.draw(st.one_of(st.integers(-10**30, 10**30),
                                st.floats(allow_nan=True, allow_infinity=True)))
    try:
        config = _load(tmp_path, {sec: {f.name: value}})
    except ConfigError as exc:
        assert f"{sec}." in str(exc) and "\n" not in str(exc)
        return
    assert getattr(getattr(config, sec), f.name) == value
    assert Config.from_dict(config.to_dict()) == config


@SETTINGS
@given(st.sampled_from(FLOATS), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nan_and_inf_are_refused(tmp_path: Path, field: tuple, bad: float) -> None:
    sec, f, _ = field
    assert f"{sec}.{f.name}: must be finite" in _error(tmp_path, {sec: {f.name: bad}})


@SETTINGS
@given(st.sampled_from(NUMERIC), st.integers(400, 2000))
def test_huge_integers_are_refused(tmp_path: Path, field: tuple, digits: int) -> None:
    sec, f, _ = field
    text = _error(tmp_path, f"[{sec}]\n{f.name} = 1{'0' * digits}\n".encode())
    assert f"{sec}.{f.name}: must be" in text and len(text) < 300


@SETTINGS
@given(st.sampled_from([s.name for s in dataclasses.fields(Config) if s.name != "seed"]),
       st.from_regex(r"[a-z_]{1,12}", fullmatch=True))
def test_unknown_keys_are_refused(tmp_path: Path, sec: str, key: str) -> None:
    known = {f.name for f in dataclasses.fields(getattr(Config(), sec))}
    if key in known:
        return
    assert f"{sec}.{key}: unknown key" in _error(tmp_path, {sec: {key: 1}})


@SETTINGS
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_arbitrary_bytes_load_or_give_a_config_error(tmp_path: Path, content: bytes) -> None:
    try:
        _load(tmp_path, content)
    except ConfigError as exc:
        assert str(exc).startswith(str(tmp_path / "c.toml")) and "\n" not in str(exc)


def test_config_file_that_is_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a regular file"):
        Config.from_toml(tmp_path)
    with pytest.raises(ConfigError, match="No such file"):
        Config.from_toml(tmp_path / "absent.toml")


@pytest.mark.parametrize(("overrides", "message"), [
    ({"nope.x": 1}, "unknown section or key 'nope.x'"),
    ({"nope": 1}, "unknown section or key 'nope'"),
    ({"mapping.nope": 1}, "unknown key 'mapping.nope'"),
    ({"seed.x": 1}, "unknown key 'seed.x'"),
    ({"mapping": 3}, "mapping: must be a [mapping] section"),
    ({"mapping.beta": "x"}, "mapping.beta: expected float"),
])
def test_replace_refuses_unknown_keys_and_wrong_sections(overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        Config().replace(**overrides)
    assert message in str(info.value)


# -- signals -----------------------------------------------------------------------------------

CFG = Config()
PIPE = SensingPipeline.from_config(CFG)
N = PIPE.n_samples
GOOD = PulseEchoSimulator.from_config(CFG).measure([0.4, 0.5], np.random.default_rng(0))


@pytest.mark.parametrize(("signal", "message"), [
    (GOOD > 0, "dtype bool"),
    (GOOD.astype(complex), "dtype complex128"),
    (GOOD.astype(object), "dtype object"),
    (np.array([None] * N), "dtype object"),
    (GOOD.astype(str), "dtype <U"),
    ("abc", "dtype <U3"),
    (np.arange(N).astype("datetime64[s]"), "dtype datetime64"),
    (np.ma.masked_array(GOOD, mask=GOOD > 0.5), "masked samples"),
    (3.0, "1-D record, got shape ()"),
    (np.stack([GOOD, GOOD]), "1-D record, got shape (2, 2000)"),
    (GOOD[:, None], "1-D record, got shape (2000, 1)"),
    (np.zeros(0), "empty record"),
    (np.zeros(N), "constant record"),
    (np.full(N, np.nan), "NaN or inf at sample 0"),
])
def test_bad_signal_is_named(signal: object, message: str) -> None:
    with pytest.raises(SignalError) as info:
        PIPE.process(signal)
    assert message in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(("fs", "message"), [
    ("1.25e6", "sampling rate must be a number in Hz"),
    (True, "sampling rate must be a number in Hz"),
    ([1.25e6], "sampling rate must be a number in Hz"),
    (float("nan"), "sampled at nan Hz"),
    (-1.25e6, "sampled at -1.25e+06 Hz"),
    (1.0e6, "sampled at 1e+06 Hz but the pipeline expects 1.25e+06 Hz"),
])
def test_bad_sampling_rate_is_named(fs: object, message: str) -> None:
    with pytest.raises(SignalError, match=message.replace("+", r"\+")):
        PIPE.process(GOOD, sampling_rate=fs)


def test_batch_names_the_bad_row_and_accepts_empty() -> None:
    assert PIPE.process_batch([]) == []
    bad = [GOOD, GOOD, np.full(N, np.inf)]
    with pytest.raises(SignalError, match="measurement 12: signal: NaN or inf"):
        PIPE.process_batch(bad, rows=[10, 11, 12])


_DTYPES = st.sampled_from([np.float16, np.float32, np.float64, np.int16, np.int64, np.uint8])


@SETTINGS
@given(hnp.arrays(_DTYPES, st.one_of(st.just(N), st.integers(0, 3 * N))))
def test_any_numeric_record_is_processed_or_refused(z: np.ndarray) -> None:
    """Any 1-D numeric record (NaN/inf included): a SignalError, or an observation whose
    first echo is None or on the r grid."""
    try:
        obs = PIPE.process(z)
    except SignalError as exc:
        assert "\n" not in str(exc)
        return
    assert obs.first_echo is None or 0.0 < obs.first_echo <= PIPE.r_grid[-1] + 1e-9
    assert np.all(np.isfinite(obs.correlation)) and np.all(np.isfinite(obs.envelope))


@SETTINGS
@given(st.integers(0, N - 1), st.integers(1, 50), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_nan_or_inf_anywhere_is_refused(start: int, length: int, bad: float) -> None:
    z = GOOD.copy()
    z[start:start + length] = bad
    with pytest.raises(SignalError, match=f"NaN or inf at sample {start}"):
        PIPE.process(z)


@SETTINGS
@given(st.floats(0.02, 0.8), st.floats(1e-6, 1e6))
def test_clipped_record_is_refused_at_any_scale(level: float, scale: float) -> None:
    """Clipping at ≤ 80 % of the echo peak flattens ≥ 3 samples per crest at 12.5 samples
    per cycle; milder clipping (1-2 samples) passes, as documented in ugw_slam.sensing.pipeline."""
    t = np.arange(N) / CFG.signal.sampling_rate
    peak = np.abs(GOOD[t > CFG.sensing.crosstalk_window_end]).max()
    z = scale * np.clip(GOOD, -level * peak, level * peak)
    with pytest.raises(SignalError, match="clipped"):
        PIPE.process(z)


# -- geometry ----------------------------------------------------------------------------------

@SETTINGS
@given(st.text(alphabet="0123456789.eExX:,+- nai", max_size=24))
def test_plate_spec_parses_or_names_the_spec(spec: str) -> None:
    try:
        w, h, angle, x0, y0 = geometry.parse_plate_spec(spec)
    except GeometryError as exc:
        assert repr(spec) in str(exc) and "\n" not in str(exc)
        return
    assert all(math.isfinite(v) for v in (w, h, angle, x0, y0)) and w > 0 and h > 0


@SETTINGS
@given(st.floats(), st.floats(), st.floats(), st.floats(), st.floats())
def test_plate_spec_from_any_numbers(w: float, h: float, a: float, x0: float,
                                     y0: float) -> None:
    spec = f"{w!r}x{h!r}:{a!r}:{x0!r},{y0!r}"
    try:
        plate = geometry.Plate.from_spec(spec)
    except GeometryError as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(plate.corners)) and plate.area > 0.0


@pytest.mark.parametrize("spec", [None, 3, b"1x1", ["1x1"]])
def test_plate_spec_must_be_text(spec: object) -> None:
    with pytest.raises(GeometryError, match="expected a string"):
        geometry.parse_plate_spec(spec)  # type: ignore[arg-type]


@pytest.mark.parametrize(("call", "message"), [
    (lambda: geometry.as_points([["a", "b"]]), "points: expected real numbers"),
    (lambda: geometry.as_points([[1, 2], [3]]), "points: expected real numbers"),
    (lambda: geometry.as_points([[1j, 0]]), "points: expected real numbers"),
    (lambda: geometry.as_points([[1, None]]), "points: contains NaN or inf"),
    (lambda: geometry.as_points(np.zeros((2, 3))), "points: expected shape (N, 2)"),
    (lambda: geometry.Plate.rectangle("1", 1.0), "must be numbers"),
    (lambda: geometry.Plate.rectangle(None, 1.0), "must be numbers"),
    (lambda: geometry.Plate.rectangle(1.0, -1.0), "must be positive"),
    (lambda: geometry.Plate.rectangle(1.0, 1.0, np.nan), "NaN or inf"),
    (lambda: geometry.Plate(np.array([[0, 0], [1e308, 0], [1e308, 1e308], [0, 1e308]])),
     "too large"),
    (lambda: geometry.Plate(np.array([[0, 0], [0, 1], [1, 1], [1, 0]])), "counter-clockwise"),
    (lambda: geometry.Plate.from_lines([1, 1], [0, np.pi / 2]), "need at least 3"),
    (lambda: geometry.sensor_position("abc"), "pose: expected real numbers"),
    (lambda: geometry.sensor_position(1.0), "pose must be (..., 3)"),
    (lambda: geometry.sensor_position([0, 0, 0], (1, 2, 3)), "offset (2,)"),
    (lambda: geometry.line_distance([[0, 0]], [1, 2], [0, 1, 2]), "r and θ must be 1-D"),
    (lambda: geometry.wrap_angle("x"), "angle: expected real numbers"),
    (lambda: geometry.plate_to_world([[0, 0]], 0.0, (1, 2, 3)), "origin: expected shape"),
    (lambda: geometry.Plate.rectangle(1, 1).contains([[0.5, 0.5]], margin=np.nan),
     "margin must be finite"),
])
def test_bad_geometry_arguments_are_named(call: typing.Callable, message: str) -> None:
    with pytest.raises(GeometryError) as info:
        call()
    assert message in str(info.value) and "\n" not in str(info.value)
