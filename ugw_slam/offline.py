"""Offline processing of a recorded format-v1 dataset: sensing → pose backend → plate mapper.

Every measurement z(t) goes through the `SensingPipeline` (eq. 3.1 correlation, eq. 3.2
envelope, Algorithm 3 / matching-pursuit first echo d*) at the dataset's own sampling rate,
with the propagation model built from the dataset's attributes (`dataset_config`) and, by
default, estimated from the records first (`ugw_slam.estimation.calibration`); the poses
come from the tracker (``ground-truth``, the thesis mode) or from a SLAM backend over the
odometry, and the `PlateMapper` gives the plate estimate (eq. 3.5). `process_dataset`
describes each step.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.config import Config, MaterialConfig
from ugw_slam.core.errors import ConfigError, DatasetError, SignalError
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.core.se2 import between, compose
from ugw_slam.estimation import BACKENDS
from ugw_slam.estimation.base import heard_echoes
from ugw_slam.estimation.calibration import Calibration, CalibrationError
from ugw_slam.estimation.calibration import calibrate as estimate_propagation
from ugw_slam.estimation.calibration import propagation_json as _propagation_json
from ugw_slam.estimation.session import SlamSession
from ugw_slam.evaluation.trajectory import max_corner_error
from ugw_slam.io.dataset import Dataset, read_dataset
from ugw_slam.mapping.clearance import gate_echoes
from ugw_slam.mapping.gated import GatedMaps
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import GRID_KINDS, PlateMapper
from ugw_slam.mapping.rectangle import RectangleEstimate
from ugw_slam.physics.material import STEEL
from ugw_slam.sensing.observation import EchoObservation
from ugw_slam.sensing.pipeline import SensingPipeline

FloatArray = NDArray[np.float64]

#: Grid margin beyond the largest first echo around the sensor path [m].
GRID_MARGIN = 0.5
#: Materials a dataset may name without giving its bulk velocities.
NAMED_MATERIALS = {"steel": STEEL}
#: Records sensed per vectorised block (bounds the memory of one batch).
SENSE_BLOCK = 256


@dataclass
class ProcessResult:
    """Outcome of `process_dataset`; arrays have one row per processed measurement."""

    backend: str
    grid: str
    config: Config                      # the configuration with the dataset's attributes
    estimate: RectangleEstimate | None  # mapper's rectangle M̂ (eq. 3.5), plate frame
    n_measurements: int                 # rows in the dataset
    n_skipped: int                      # rows without a pose (ground truth) or odometry
    n_echoes_detected: int
    n_echoes_gated: int                 # first echoes the echo gate dropped (ground truth)
    rows: NDArray[np.intp]              # dataset row of each processed measurement
    times: FloatArray                   # (N,) [s]
    trajectory: FloatArray              # (N, 3) robot poses used (plate frame)
    sensor_xy: FloatArray               # (N, 2) sensor positions pose ∘ offset
    echoes: list[float | None]          # first echo d* [m] per processed measurement
    observations: list[EchoObservation]
    mapper: PlateMapper
    plate_true: Plate | None = None     # /ground_truth corners, when the file has them
    plate_landmark: Plate | None = None  # SLAM backends: the backend's own plate estimate
    calibration: Calibration | None = None  # the estimated propagation model
    calibration_skipped: str | None = None  # why it was not estimated (None: it was, or off)

    @property
    def plate_estimate(self) -> Plate | None:
        return None if self.estimate is None else self.estimate.plate

    @property
    def n_processed(self) -> int:
        return len(self.rows)

    @property
    def corner_error(self) -> float | None:
        """Largest matched corner distance to the ground truth [m], when both exist."""
        if self.plate_true is None or self.plate_estimate is None:
            return None
        return max_corner_error(self.plate_estimate, self.plate_true)

    def to_json(self) -> dict[str, Any]:
        """The result.json fields of `ugw process` (docs/result-format.md)."""
        est = self.plate_estimate
        return {
            "backend": self.backend, "grid": self.grid,
            "plate_estimate": {"corners": None if est is None else est.corners.tolist()},
            "plate_true": {"corners": None if self.plate_true is None
                           else self.plate_true.corners.tolist()},
            "corner_error_m": self.corner_error,
            "plate_landmark": (None if self.plate_landmark is None
                               else self.plate_landmark.to_json()),
            "n_measurements": self.n_measurements, "n_processed": self.n_processed,
            "n_skipped": self.n_skipped, "n_echoes_detected": self.n_echoes_detected,
            "n_echoes_gated": self.n_echoes_gated,
            "trajectory": {"frame": "plate (dataset)", "rows": self.rows.tolist(),
                           "time": self.times.tolist(), "pose": self.trajectory.tolist(),
                           "sensor_xy": self.sensor_xy.tolist()},
            "echo_m": self.echoes,
            "grid_spec": {"origin": list(self.mapper.spec.origin),
                          "cell": self.mapper.spec.cell, "shape": list(self.mapper.spec.shape)},
            "propagation": _propagation_json(self.config, self.calibration,
                                             self.calibration_skipped),
        }


def _material(dataset: Dataset, current: MaterialConfig) -> MaterialConfig:
    """[material] for the dataset: its bulk velocities, else its named material."""
    meta, where = dataset.meta, str(dataset.path)
    c_l, c_t = meta.longitudinal_velocity, meta.transverse_velocity
    if (c_l is None) != (c_t is None):
        raise DatasetError(f"{where}: attributes 'longitudinal_velocity' and "
                           "'transverse_velocity' must be given together")
    if c_l is not None:
        return dataclasses.replace(current, name=meta.material, longitudinal_velocity=c_l,
                                   transverse_velocity=c_t)
    if meta.material.lower() == current.name.lower():
        return current
    named = NAMED_MATERIALS.get(meta.material.lower())
    if named is None:
        raise DatasetError(f"{where}: attribute 'material' = {meta.material!r} is unknown "
                           f"(known: {', '.join(NAMED_MATERIALS)}); give the file "
                           "longitudinal_velocity/transverse_velocity attributes or a config "
                           f"with [material] name = {meta.material!r}")
    return MaterialConfig(name=meta.material, youngs_modulus=named.youngs_modulus,
                          poisson_ratio=named.poisson_ratio, density=named.density)


def dataset_config(dataset: Dataset, config: Config) -> Config:
    """`config` with the signal, plate thickness, material and sensor offset of the dataset."""
    meta = dataset.meta
    try:
        return config.replace(**{
            "material": _material(dataset, config.material),
            "signal.sampling_rate": meta.sampling_rate,
            "signal.center_frequency": meta.center_frequency,
            "signal.cycles": meta.cycles,
            "signal.record_duration": dataset.n_samples / meta.sampling_rate,
            "plate.thickness": meta.plate_thickness,
            "robot.sensor_offset_x": meta.sensor_offset[0],
            "robot.sensor_offset_y": meta.sensor_offset[1]})
    except ConfigError as exc:
        raise DatasetError(f"{dataset.path}: dataset attributes do not give a usable "
                           f"configuration ({exc})") from None


def grid_for_path(sensor_xy: FloatArray, echoes: list[float | None], config: Config,
                  slack: float = 0.0) -> GridSpec:
    """Grid covering the sensor path plus max(d*) + GRID_MARGIN (≤ r_max) and `slack`."""
    found = [e for e in echoes if e is not None]
    reach = min(max(found, default=0.0) + GRID_MARGIN, config.sensing.r_max)
    lo, hi = sensor_xy.min(axis=0), sensor_xy.max(axis=0)
    return GridSpec.covering((float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
                             config.mapping.cell_size, max(reach, GRID_MARGIN) + slack)


def _sense(pipeline: SensingPipeline, dataset: Dataset,
           rows: NDArray[np.intp]) -> list[EchoObservation]:
    """Observations of the dataset rows, in blocks of SENSE_BLOCK records."""
    fs = dataset.meta.sampling_rate
    out: list[EchoObservation] = []
    for k in range(0, len(rows), SENSE_BLOCK):
        block = rows[k:k + SENSE_BLOCK]
        try:
            out += pipeline.process_batch(dataset.signal[block], fs, rows=block.tolist())
        except SignalError as exc:
            raise DatasetError(f"{dataset.path}: /measurements/signal: {exc}") from None
    return out


def calibrate_dataset(ds: Dataset, cfg: Config) -> tuple[Calibration | None, str | None]:
    """The propagation model estimated from the rows with a tracker pose, or (None, why not)
    when they do not determine it (`ugw_slam.estimation.calibration.calibrate`)."""
    rows = np.flatnonzero(np.isfinite(ds.pose).all(axis=1))
    if rows.size == 0:
        return None, "no tracker pose"
    xy = sensor_position(ds.pose[rows], np.asarray(ds.meta.sensor_offset, dtype=float))
    try:
        return estimate_propagation(cfg, ds.signal[rows], xy, rows=rows.tolist()), None
    except CalibrationError as exc:
        return None, str(exc)
    except SignalError as exc:
        raise DatasetError(f"{ds.path}: /measurements/signal: {exc}") from None


def process_dataset(dataset: Dataset | str | Path, config: Config | None = None,
                    backend: str = "ground-truth", grid: str = "occupancy", *,
                    tracker_priors: bool = True, calibrate: bool | None = None
                    ) -> ProcessResult:
    """Echoes, poses and plate estimate of a recorded run.

    The propagation model is built from the dataset's attributes (sampling_rate,
    center_frequency, cycles, plate_thickness, and the bulk velocities or the named
    material), which override the configuration. The record length of the configuration
    becomes the dataset's n_samples / sampling_rate. The records are sensed in blocks
    (`SensingPipeline.process_batch`: one matrix product for eq. 3.1 and one Hilbert
    transform for eq. 3.2 over the whole block).

    Poses (x, y, yaw of the robot's rotation centre, in the dataset's plate frame):

    - ``ground-truth`` (the thesis mode): the tracker poses /measurements/pose as given
      (vectorised; no backend object is needed); rows without a tracker pose (NaN) are
      skipped and counted in `ProcessResult.n_skipped`; the first echoes pass the
      exploration loop's echo gate (`gate_echoes`: explorer.echo_gate above the 1-Lipschitz
      bound of the earlier ones is dropped), so a recorded exploration gives the live loop's
      plate estimate;
    - ``dead-reckoning`` / ``ekf`` / ``factor-graph``: the odometry increments
      u_i = (o_{i−1})⁻¹ ∘ o_i of /measurements/odometry (rows without odometry are skipped;
      the increment across a gap is exact), the first echo of each measurement, and the
      tracker poses as priors where present (`tracker_priors`). The start pose is the first
      tracker pose, or the first odometry pose when the run has none (odometry frame = plate
      frame). The backend's plate landmark is seeded with the beamforming rectangle once it
      is stable (`PlateStability`), as in the live loop.

    Sensor positions are pose ∘ sensor_offset. The grids of `PlateMapper` are sized to cover
    the sensor path plus a margin of the largest first echo + `GRID_MARGIN` (at least
    `GRID_MARGIN`, at most sensing.r_max): the edges the data can locate lie within echo
    range of the path. With a SLAM backend the maps are rebuilt at the final smoothed poses.

    `tracker_priors` (SLAM backends): give the tracker poses to the backend as priors;
    when false only the start pose comes from the tracker.

    `calibrate` (default: propagation.calibrate, true): estimate the propagation model from
    the records at the tracked positions first (`calibrate_dataset`) and sense with it; the
    result's configuration holds the estimate in [propagation] (calibrate = false, so that it
    repeats the run). When the data do not determine the model, the configured one is kept
    and `ProcessResult.calibration_skipped` says why. False keeps the configured model.
    """
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    if backend not in BACKENDS:
        raise ConfigError(f"backend: must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if grid not in GRID_KINDS:
        raise ConfigError(f"grid: must be one of {', '.join(GRID_KINDS)}; got {grid!r}")
    if len(ds) == 0:
        raise DatasetError(f"{ds.path}: no measurements")
    cfg = dataset_config(ds, config if config is not None else Config())
    try:
        pipeline = SensingPipeline.from_config(cfg)
    except ConfigError as exc:
        raise DatasetError(f"{ds.path}: records of {ds.signal.shape[1]} samples at "
                           f"{ds.meta.sampling_rate:g} Hz cannot be processed: {exc}") from None
    calibration, skipped = None, None
    if cfg.propagation.calibrate if calibrate is None else calibrate:
        calibration, skipped = calibrate_dataset(ds, cfg)
        if calibration is not None:
            cfg = calibration.config
            pipeline = SensingPipeline.from_config(cfg)
    elif cfg.propagation.calibrate:
        cfg = cfg.replace(**{"propagation.calibrate": False})
    offset = np.asarray(ds.meta.sensor_offset, dtype=float)
    plate_true = None if ds.ground_truth_corners is None else Plate(ds.ground_truth_corners)
    landmark = None
    n_gated = 0
    if backend == "ground-truth":
        rows = np.flatnonzero(np.isfinite(ds.pose).all(axis=1))
        if rows.size == 0:
            raise DatasetError(f"{ds.path}: /measurements/pose has no tracker pose; use a "
                               "backend that runs on odometry (dead-reckoning, ekf, "
                               "factor-graph)")
        poses = ds.pose[rows]
        sensor_xy = sensor_position(poses, offset)
        observations = (_sense(pipeline, ds, rows) if calibration is None
                        else list(calibration.observations))
        detected = [o.first_echo for o in observations]
        spec = grid_for_path(sensor_xy, detected, cfg)
        echoes = gate_echoes(spec, sensor_xy, detected, cfg.explorer.echo_gate,
                             cfg.explorer.echo_tolerance, cfg.explorer.bootstrap_measurements)
        n_gated = sum(d is not None and e is None for d, e in zip(detected, echoes, strict=True))
        observations = [o if o.first_echo == e else dataclasses.replace(o, first_echo=e)
                        for o, e in zip(observations, echoes, strict=True)]
        mapper = PlateMapper(cfg, spec, grid)
        for p, obs in zip(sensor_xy, observations, strict=True):
            mapper.update(p, obs)
    else:
        rows, poses, maps, landmark, observations, n_gated = _run_backend(
            ds, cfg, backend, grid, pipeline, tracker_priors)
        echoes = [o.first_echo for o in observations]
        sensor_xy = sensor_position(poses, offset)
        mapper = maps.mapper
    return ProcessResult(
        backend=backend, grid=grid, config=cfg, estimate=mapper.estimate(),
        n_measurements=len(ds), n_skipped=len(ds) - len(rows),
        n_echoes_detected=sum(e is not None for e in echoes) + n_gated, n_echoes_gated=n_gated,
        rows=rows,
        times=ds.time[rows], trajectory=poses, sensor_xy=sensor_xy, echoes=echoes,
        observations=observations, mapper=mapper, plate_true=plate_true,
        plate_landmark=landmark, calibration=calibration, calibration_skipped=skipped)


def _run_backend(ds: Dataset, cfg: Config, kind: str, grid: str, pipeline: SensingPipeline,
                 tracker_priors: bool
                 ) -> tuple[NDArray[np.intp], FloatArray, GatedMaps, Plate | None,
                            list[EchoObservation], int]:
    """The SLAM session of the loop (`SlamSession`) over the rows with odometry: the maps
    take each measurement at the backend's sensor position through the echo gate and follow
    the smoothed trajectory. Returns the rows, the final poses, the maps at them, the
    landmark, each row's observation as the gate passed it, and how many echoes it dropped."""
    rows = np.flatnonzero(np.isfinite(ds.odometry).all(axis=1))
    if rows.size == 0:
        raise DatasetError(f"{ds.path}: /measurements/odometry has no finite row; backend "
                           f"{kind!r} needs odometry (use ground-truth)")
    odo = ds.odometry[rows]
    tracked = np.flatnonzero(np.isfinite(ds.pose[rows]).all(axis=1))
    start = ds.pose[rows[tracked[0]]] if tracked.size else odo[0]
    # Start pose: the first tracker pose, carried back to the first row by odometry.
    if tracked.size:
        start = compose(start, between(odo[tracked[0]], odo[0]))
    increments = np.vstack([np.zeros(3)] + [between(a, b) for a, b in zip(odo[:-1], odo[1:],
                                                                          strict=True)])
    detected = _sense(pipeline, ds, rows)
    # A grid with room for odometry drift around the dead-reckoned path.
    dead = _chain(start, increments)
    path_length = float(np.sum(np.hypot(increments[:, 0], increments[:, 1])))
    offset = np.asarray(ds.meta.sensor_offset, dtype=float)
    spec = grid_for_path(sensor_position(dead, offset), [o.first_echo for o in detected], cfg,
                         slack=0.2 * path_length + 0.1)
    maps = GatedMaps(cfg, spec, grid)
    # propagation.online is for explore/live: here the model was estimated from the whole
    # recording first (or stated), so the graph does not estimate a distance scale again
    session = SlamSession(cfg.replace(**{"backend.kind": kind, "propagation.online": False}),
                          start, maps)
    mapped: list[int] = []
    held = cfg.explorer.bootstrap_measurements
    maps.hold()
    for k, (i, obs) in enumerate(zip(rows, detected, strict=True)):
        ext = ds.pose[i] if tracker_priors or k == 0 else None
        pose = session.add(increments[k], heard_echoes(obs, cfg.backend.further_echoes), ext)
        xy = session.sensor_xy(pose)
        if spec.contains(xy[None, :])[0]:
            maps.add(xy, obs, session.index)
            mapped.append(k)
        if k == held - 1:
            maps.release()
        session.follow(pose)
    if len(rows) < held:
        maps.release()
    session.finish()
    observations = list(detected)
    for k, obs in zip(mapped, maps.gated, strict=True):
        observations[k] = obs
    n_gated = sum(d.first_echo is not None and g.first_echo is None
                  for d, g in zip(detected, observations, strict=True))
    return rows, session.poses(), maps, session.plate(), observations, n_gated


def _chain(start: FloatArray, increments: FloatArray) -> FloatArray:
    """Dead-reckoned poses x_i = x_{i−1} ∘ u_i from `start`."""
    out = np.empty((len(increments), 3))
    pose = start
    for k, u in enumerate(increments):
        pose = compose(pose, u)
        out[k] = pose
    return out
