"""The record of one exploration run, as result.json holds it (docs/result-format.md).

The engine fills the beliefs (plate estimate, distances, echoes, counts); the simulated world
(or the live loop's recorder) fills the truth (true plate, coverage, true sensor positions,
closest approach, true trajectory). Lists hold one entry per measurement, world frame.
`load_result` reads a result.json back into the `ExplorationResult` that wrote it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError, ResultError
from ugw_slam.core.geometry import Plate
from ugw_slam.io.results import read_json

if TYPE_CHECKING:
    from explorer.engine.explorer import RunLog
    from explorer.planning.planner import FrontierPlanner
    from ugw_slam.mapping.gated import GatedMaps


#: a run stopped by Ctrl-C or SIGTERM (exit code 130)
STOP_INTERRUPTED = "interrupted"
#: stops after which the robot is not known to be safe, or a part failed (exit code 3):
#: off the plate, the estimate contradicts itself or left the grid, the acquisition, the
#: tracker, the signal or the robot failed (or the robot stopped of itself)
FAULT_STOPS: frozenset[str] = frozenset({
    "sensor_off_plate", "inconsistent_estimate", "estimate_off_grid", "acquisition_fault",
    "tracker_lost", "signal_lost", "robot_fault", "robot_stopped", "robot_timeout"})
#: marks a key of result.json that `ExplorationResult.from_json` cannot do without
_REQUIRED = object()


@dataclass
class ExplorationResult:
    """One exploration run; lists hold one entry per measurement (world frame)."""

    strategy: str
    grid: str
    backend: str
    seed: int
    plate_true: Plate | None
    plate_estimate: Plate | None
    distance_m: list[float]
    coverage: list[float]
    error_coverage: list[float]
    sensor_xy: list[list[float]]
    echo_m: list[float | None]
    min_edge_distance_m: float
    stopped_because: str
    steps: int
    robot: str = "particle"
    replans: int = 0
    echoes_rejected: int = 0
    unreachable_frontiers: int = 0
    # SLAM mode only: (N, 3) estimated and true robot poses at the measurements, the SLAM
    # errors of `slam_errors`, the numbers of map rebuilds and of landmark re-seedings
    trajectory_estimate: list[list[float]] | None = None
    trajectory_true: list[list[float]] | None = None
    slam: dict[str, float] | None = None
    rebuilds: int = 0
    reseeds: int = 0
    #: tracker poses the SLAM backend was given (backend.tracker_fix_every)
    tracker_fixes: int = 0
    #: the heading the robot was set down with [deg, plate frame]; None when not known
    start_heading_deg: float | None = None
    #: the propagation model of the run and its online estimates (`OnlinePropagation.report`)
    propagation: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The result.json fields of docs/result-format.md ("ugw explore"); SLAM runs add
        ate_rmse_m and max_corner_error_m (world frame, the targets), their SE(2)-aligned
        values, and the estimated and true trajectories."""
        out = {
            "strategy": self.strategy, "grid": self.grid, "backend": self.backend,
            "seed": self.seed, "robot": self.robot, "start_heading_deg": self.start_heading_deg,
            "plate_true": (self.plate_true.to_json() if self.plate_true is not None
                           else {"corners": None}),
            "plate_estimate": (self.plate_estimate.to_json() if self.plate_estimate is not None
                               else {"corners": None}),
            "trace": {"distance_m": self.distance_m, "coverage": self.coverage,
                      "error_coverage": self.error_coverage, "sensor_xy": self.sensor_xy,
                      "echo_m": self.echo_m},
            "min_edge_distance_m": self.min_edge_distance_m,
            "distance_m": self.distance_m[-1] if self.distance_m else 0.0,
            "coverage": self.coverage[-1] if self.coverage else 0.0,
            "steps": self.steps, "stopped_because": self.stopped_because,
            "replans": self.replans, "echoes_rejected": self.echoes_rejected,
            "unreachable_frontiers": self.unreachable_frontiers,
        }
        if self.propagation is not None:
            out["propagation"] = self.propagation
        if self.slam is not None:
            out.update({
                "ate_rmse_m": self.slam["ate_raw_m"],
                "max_corner_error_m": _finite_or_none(self.slam["corner_raw_m"]),
                "ate_rmse_aligned_m": self.slam["ate_m"],
                "max_corner_error_aligned_m": _finite_or_none(self.slam["corner_m"]),
                "map_rebuilds": self.rebuilds, "landmark_reseeds": self.reseeds,
                "tracker_fixes": self.tracker_fixes,
                "trajectory": {"frame": "world", "pose": "robot (x, y, yaw)",
                               "estimate": self.trajectory_estimate,
                               "true": self.trajectory_true}})
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any], source: str = "result.json"
                  ) -> ExplorationResult:
        """The result whose `to_json` (or `ugw live`'s result.json) is `data`: null numbers
        come back as NaN (a corner error as inf), null traces as []; the keys to_json does
        not write (provenance, wall_time_s, the live loop's own) are left out. A missing
        key or a bad value raises ResultError naming `source` and the key."""
        def get(key: str, convert: Callable[[Any], Any], default: Any = _REQUIRED) -> Any:
            value: Any = data
            for part in key.split("."):
                if not isinstance(value, Mapping) or part not in value:
                    if default is not _REQUIRED:
                        return default
                    raise ResultError(f"{source}: {key}: missing (not the result.json of "
                                      "ugw explore or ugw live?)")
                value = value[part]
            try:
                return convert(value)
            except (TypeError, ValueError, GeometryError) as exc:
                raise ResultError(f"{source}: {key}: {' '.join(str(exc).split())}") from None

        slam = None
        if "ate_rmse_m" in data:
            slam = {"ate_raw_m": get("ate_rmse_m", _number),
                    "corner_raw_m": get("max_corner_error_m", _corner_error),
                    "ate_m": get("ate_rmse_aligned_m", _number),
                    "corner_m": get("max_corner_error_aligned_m", _corner_error)}
        trajectory = "trajectory" in data
        return cls(
            strategy=get("strategy", _text), grid=get("grid", _text),
            backend=get("backend", _text), seed=get("seed", int),
            plate_true=get("plate_true.corners", _plate),
            plate_estimate=get("plate_estimate.corners", _plate),
            distance_m=get("trace.distance_m", _floats),
            coverage=get("trace.coverage", _floats),
            error_coverage=get("trace.error_coverage", _floats),
            sensor_xy=get("trace.sensor_xy", _rows),
            echo_m=get("trace.echo_m", _echoes),
            min_edge_distance_m=get("min_edge_distance_m", _number),
            stopped_because=get("stopped_because", _text), steps=get("steps", int),
            robot=get("robot", _text, "particle"), replans=get("replans", int, 0),
            echoes_rejected=get("echoes_rejected", int, 0),
            unreachable_frontiers=get("unreachable_frontiers", int, 0),
            trajectory_estimate=get("trajectory.estimate", _rows) if trajectory else None,
            trajectory_true=get("trajectory.true", _rows) if trajectory else None,
            slam=slam, rebuilds=get("map_rebuilds", int, 0),
            reseeds=get("landmark_reseeds", int, 0),
            tracker_fixes=get("tracker_fixes", int, 0),
            start_heading_deg=get("start_heading_deg", _optional_number, None),
            propagation=get("propagation", dict, None))


def load_result(path: str | Path) -> ExplorationResult:
    """The `ExplorationResult` of a run of ``ugw explore`` (or ``ugw live``) from its
    result.json, or from the run folder that holds one (`ExplorationResult.from_json`).

    A missing or unreadable file, bad JSON, or the result of another subcommand (benchmark,
    process, ...) raises ResultError naming the file; read those with `json`.
    """
    path = Path(path)
    file = path / "result.json" if path.is_dir() else path
    return ExplorationResult.from_json(read_json(file, "result.json"), str(file))


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError(f"expected a string, got {value!r:.40}")
    return value


def _number(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _optional_number(value: Any) -> float | None:
    return None if value is None else float(value)


def _corner_error(value: Any) -> float:
    return float("inf") if value is None else float(value)


def _floats(values: Any) -> list[float]:
    return [] if values is None else [float(v) for v in values]


def _echoes(values: Any) -> list[float | None]:
    return [None if v is None else float(v) for v in values]


def _rows(values: Any) -> list[list[float]]:
    return [[float(v) for v in row] for row in values]


def _plate(corners: Any) -> Plate | None:
    return None if corners is None else Plate(np.asarray(corners, dtype=float))


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


class GroundTruth(Protocol):
    """What a world that knows the plate records of a run (explorer.sim.world)."""

    plate: Plate
    coverage: list[float]
    error_coverage: list[float]
    sensor_xy: list[list[float]]
    min_edge: float
    start_heading_deg: float


def exploration_result(config: Config, log: RunLog, maps: GatedMaps, planner: FrontierPlanner,
                       truth: GroundTruth | None = None) -> ExplorationResult:
    """The engine's log, maps and planner (and the truth, when a world knows it) as one
    `ExplorationResult`; without truth (the lab) there is no true plate, coverage or
    closest approach, and the sensor path is the believed one."""
    estimate = maps.mapper.estimate()
    return ExplorationResult(
        strategy=planner.strategy.name, grid=maps.grid, backend=config.backend.kind,
        seed=config.seed, plate_true=None if truth is None else truth.plate,
        plate_estimate=estimate.plate if estimate is not None else None,
        distance_m=log.distance_m, coverage=[] if truth is None else truth.coverage,
        error_coverage=[] if truth is None else truth.error_coverage,
        sensor_xy=log.sensor_xy if truth is None else truth.sensor_xy, echo_m=log.echo_m,
        min_edge_distance_m=float("nan") if truth is None else truth.min_edge,
        stopped_because=log.stopped_because, steps=len(log.distance_m),
        robot=config.robot.kind, replans=planner.replans, echoes_rejected=maps.rejected,
        unreachable_frontiers=planner.unreachable,
        start_heading_deg=None if truth is None else truth.start_heading_deg)
