"""Named, seeded fault injectors for the simulated exploration (beyond the thesis).

Each scenario (`SCENARIOS`) has one strength parameter and wraps one raw part of a simulated
run (explorer.sim.run.RawParts: the pipeline, the tracker or the record) before the engine is
wired, without touching the engine (`FaultWrap`, whose docstring has the table of scenarios);
wheel_slip, model_mismatch, thickness_mismatch, transducer_shift and attenuation change the
run's configuration instead (`configure`; the last four make the simulator's true propagation
disagree with the pipeline's model). Every injector draws from its own generator, seeded from
the run seed and the scenario name, and counts its draws and its hits.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError, HardwareError
from ugw_slam.sensing.observation import EchoObservation

if TYPE_CHECKING:
    from explorer.engine.localizers import Tracker
    from explorer.sim.run import RawParts
    from explorer.sim.world import SimulatedWorld

FloatArray = NDArray[np.float64]

#: too-long outliers: the true distance plus U(LONG_EXCESS) [m]
LONG_EXCESS = (0.05, 0.50)
#: too-short outliers: the true distance times U(SHORT_FACTOR)
SHORT_FACTOR = (0.3, 0.9)
#: tag jumps: displacement U(JUMP_RANGE) [m] in a uniform direction
JUMP_RANGE = (0.05, 0.20)
#: NaN frames: a run of 1..NAN_RUN NaN samples at a uniform position
NAN_RUN = 64
#: transducer_shift: the true transducer's −6 dB bandwidth over its centre frequency
SHIFT_BANDWIDTH = 0.6


@dataclass(frozen=True)
class Scenario:
    """A named fault: its default strength, the strength's unit and admissible range."""

    name: str
    default: float
    unit: str
    lo: float = 0.0
    hi: float = 1.0

    def check(self, strength: float) -> float:
        """`strength` as a float, or ConfigError naming the scenario and the value."""
        try:
            value = float(strength)
        except (TypeError, ValueError):
            raise ConfigError(f"scenario {self.name}: strength must be a number, "
                              f"got {strength!r}") from None
        if not (np.isfinite(value) and self.lo <= value <= self.hi):
            raise ConfigError(f"scenario {self.name}: strength must be in [{self.lo:g}, "
                              f"{self.hi:g}] ({self.unit}), got {strength!r}")
        return value


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("none", 0.0, "-", 0.0, 0.0),
    Scenario("outlier_long", 0.1, "share of first echoes"),
    Scenario("outlier_short", 0.1, "share of first echoes"),
    Scenario("dropped_echo", 0.1, "share of first echoes"),
    Scenario("tag_noise", 0.01, "position std [m]"),
    Scenario("tag_dropout", 0.1, "share of tracker readings"),
    Scenario("tag_jump", 0.1, "share of tracker readings"),
    Scenario("daq_timeout", 0.1, "share of acquisition attempts"),
    Scenario("daq_nan", 0.1, "share of records"),
    Scenario("wheel_slip", 0.1, "slip std, share of the motion"),
    Scenario("model_mismatch", 0.03, "relative velocity error", -0.3, 0.3),
    Scenario("thickness_mismatch", 0.15, "relative thickness error", -0.2, 0.3),
    Scenario("transducer_shift", 0.1, "relative centre-frequency shift", -0.3, 0.3),
    Scenario("attenuation", 3.0, "dB/m", 0.0, 20.0),
)}


def scenario(name: str) -> Scenario:
    """The registered scenario `name` (ConfigError listing the known ones)."""
    if name not in SCENARIOS:
        raise ConfigError(f"scenario {name!r}: unknown (known: {', '.join(SCENARIOS)})")
    return SCENARIOS[name]


def fault_rng(seed: int, name: str) -> np.random.Generator:
    """The dedicated generator of scenario `name` in the run with `seed`."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(
        name.encode()),)))


class Injector:
    """A fault that fires with probability `rate` per draw; counts `draws` and `hits`."""

    def __init__(self, rate: float, rng: np.random.Generator) -> None:
        self.rate = float(rate)
        self.rng = rng
        self.draws = 0
        self.hits = 0

    def fires(self) -> bool:
        self.draws += 1
        hit = bool(self.rng.random() < self.rate)
        self.hits += hit
        return hit


class EchoFault(Injector):
    """A pipeline whose first echo d* is, with probability `rate`, too long, too short or
    lost (`kind` = "long", "short", "drop"); `true_distance()` is the ideal d*."""

    def __init__(self, pipeline: Any, kind: str, rate: float, rng: np.random.Generator,
                 true_distance: Callable[[], float]) -> None:
        super().__init__(rate, rng)
        if kind not in ("long", "short", "drop"):
            raise ConfigError(f"EchoFault kind: must be long, short or drop; got {kind!r}")
        self.pipeline = pipeline
        self.kind = kind
        self.true_distance = true_distance

    def process(self, signal: ArrayLike) -> EchoObservation:
        obs = self.pipeline.process(signal)
        if not self.fires():
            return obs
        if self.kind == "drop":
            return dataclasses.replace(obs, first_echo=None)
        d = self.true_distance()
        if self.kind == "long":
            value = d + self.rng.uniform(*LONG_EXCESS)
        else:
            value = d * self.rng.uniform(*SHORT_FACTOR)
        return dataclasses.replace(obs, first_echo=float(value))

    def __getattr__(self, name: str) -> Any:  # r_grid, sampling_rate, … of the pipeline
        return getattr(self.pipeline, name)


class TagFault(Injector):
    """A tracker whose reading has Gaussian noise (`kind` "noise", std = `strength`), is
    LOST (NaN, "dropout") or displaced by U(JUMP_RANGE) ("jump") with probability
    `strength`; the heading passes through."""

    def __init__(self, tracker: Tracker, kind: str, strength: float,
                 rng: np.random.Generator) -> None:
        super().__init__(1.0 if kind == "noise" else strength, rng)
        if kind not in ("noise", "dropout", "jump"):
            raise ConfigError(f"TagFault kind: must be noise, dropout or jump; got {kind!r}")
        self.tracker = tracker
        self.kind = kind
        self.std = strength if kind == "noise" else 0.0

    def heading(self) -> float:
        return self.tracker.heading()

    def sensor_xy(self) -> FloatArray:
        p = np.array(self.tracker.sensor_xy(), dtype=float)
        if not self.fires():
            return p
        if self.kind == "noise":
            return p + self.rng.normal(0.0, self.std, 2)
        if self.kind == "dropout":
            return np.full(2, np.nan)
        angle = self.rng.uniform(0.0, 2.0 * np.pi)
        return p + self.rng.uniform(*JUMP_RANGE) * np.array([np.cos(angle), np.sin(angle)])


class DaqFault(Injector):
    """An acquisition that, with probability `rate`, raises HardwareError (`kind`
    "timeout") or returns its record with a run of NaN samples ("nan")."""

    def __init__(self, acquire: Callable[[FloatArray], FloatArray], kind: str, rate: float,
                 rng: np.random.Generator) -> None:
        super().__init__(rate, rng)
        if kind not in ("timeout", "nan"):
            raise ConfigError(f"DaqFault kind: must be timeout or nan; got {kind!r}")
        self.acquire = acquire
        self.kind = kind

    def __call__(self, true_xy: FloatArray) -> FloatArray:
        if self.kind == "timeout" and self.fires():
            raise HardwareError("simulated DAQ timeout (fault injection)")
        z = np.array(self.acquire(true_xy), dtype=float)
        if self.kind == "nan" and self.fires():
            n = int(self.rng.integers(1, NAN_RUN + 1))
            start = int(self.rng.integers(0, max(z.size - n, 0) + 1))
            z[start:start + n] = np.nan
        return z


def configure(config: Config, name: str, strength: float) -> Config:
    """The run's configuration under scenario `name`: wheel_slip sets robot.slip_noise,
    model_mismatch simulation.velocity_scale = 1 − ε, thickness_mismatch
    simulation.thickness = plate.thickness · (1 − ε), transducer_shift
    simulation.transducer_center_shift = ε with bandwidth SHIFT_BANDWIDTH, attenuation
    simulation.attenuation_db_per_m; the others leave it unchanged."""
    value = scenario(name).check(strength)
    if name == "wheel_slip":
        return config.replace(**{"robot.slip_noise": value})
    if name == "model_mismatch":
        return config.replace(**{"simulation.velocity_scale": 1.0 - value})
    if name == "thickness_mismatch":
        return config.replace(**{"simulation.thickness": config.plate.thickness * (1.0 - value)})
    if name == "transducer_shift":
        return config.replace(**{"simulation.transducer_center_shift": value,
                                 "simulation.transducer_bandwidth": SHIFT_BANDWIDTH})
    if name == "attenuation":
        return config.replace(**{"simulation.attenuation_db_per_m": value})
    return config


@dataclass
class FaultWrap:
    """Wraps the raw part of a simulated run that scenario `name` perturbs (table below);
    `injector` is the wrapper it made, for its counts.

    | scenario           | strength                   | part wrapped                               |
    |--------------------|----------------------------|--------------------------------------------|
    | none               | —                          | nothing (the baseline)                     |
    | outlier_long       | share p of first echoes    | pipeline: d* → d + U(5, 50) cm             |
    | outlier_short      | share p of first echoes    | pipeline: d* → d · U(0.3, 0.9)             |
    | dropped_echo       | share p of first echoes    | pipeline: d* → None                        |
    | tag_noise          | position std [m]           | tracker: + N(0, std²) per axis             |
    | tag_dropout        | share p of readings        | tracker: LOST (NaN)                        |
    | tag_jump           | share p of readings        | tracker: moved U(5, 20) cm                 |
    | daq_timeout        | share p of DAQ attempts    | record raises HardwareError                |
    | daq_nan            | share p of records         | record: a run of 1-64 NaN samples          |
    | wheel_slip         | slip std, share of motion  | config robot.slip_noise                    |
    | model_mismatch     | relative velocity error ε  | config velocity_scale = 1 − ε              |
    | thickness_mismatch | relative thickness error ε | config thickness = plate.thickness·(1 − ε) |
    | transducer_shift   | relative centre shift ε    | config transducer_center_shift = ε, bw 0.6 |
    | attenuation        | loss [dB/m]                | config attenuation_db_per_m = loss         |

    The config keys of model_mismatch and the three after it are in [simulation] (the
    true propagation; bw: transducer_bandwidth, SHIFT_BANDWIDTH).

    d is the true distance from the sensor to the nearest edge (the ideal d*), so an outlier
    is wrong by construction, also where the detector saw no echo. Only d* is replaced: z'(r)
    and z(r), and so the beamforming map, still hold the true echoes (the detector's failure
    mode). model_mismatch ε > 0 makes the true waves slower than the pipeline's model, so
    echoes are overestimated by the share ε: the unsafe direction. thickness_mismatch ε > 0
    makes the true plate thinner than stated: A0 is slower at the lower frequency-thickness,
    so echoes are too long by the A0 group-velocity ratio (2.7 % at 15 %, 6 mm, 100 kHz).
    transducer_shift moves and narrows the true echo spectrum; attenuation weakens the
    farther echoes against the nearest one and the noise (which follows the nearest).
    """

    name: str
    strength: float
    seed: int
    injector: Injector | None = None

    def __call__(self, raw: RawParts, world: SimulatedWorld) -> RawParts:
        value = scenario(self.name).check(self.strength)
        rng = fault_rng(self.seed, self.name)
        kind = self.name.partition("_")[2]
        if self.name in ("outlier_long", "outlier_short", "dropped_echo"):
            self.injector = EchoFault(raw.pipeline,
                                      "drop" if self.name == "dropped_echo" else kind,
                                      value, rng, world.true_distance)
            return dataclasses.replace(raw, pipeline=self.injector)
        if self.name.startswith("tag_"):
            self.injector = TagFault(raw.tracker, kind, value, rng)
            return dataclasses.replace(raw, tracker=self.injector)
        if self.name.startswith("daq_"):
            self.injector = DaqFault(raw.record, kind, value, rng)
            return dataclasses.replace(raw, record=self.injector)
        return raw
