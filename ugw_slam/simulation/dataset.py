"""Synthetic format-v1 datasets from the pulse-echo simulator (paths: `simulate_dataset`).

A path is a sequence of true robot poses (x, y, yaw) in the world frame, which plays the
tracker's frame (docs/dataset-format.md); the sensor sits at pose ∘ sensor_offset.
Per pose the file gets:
- z(t) from `PulseEchoSimulator` at the true sensor position (SNR, S0, second-order echoes,
  crosstalk, outliers and the model mismatch of the [simulation] truth keys velocity_scale,
  thickness, transducer_center_shift, transducer_bandwidth, attenuation_db_per_m; the
  file's velocity and thickness attributes are the nominal material's and plate.thickness,
  so a mismatch stays a mismatch when processed, and the description names it);
- a tracker pose: the true pose plus N(0, simulation.tracker_position_noise²) per axis and
  N(0, simulation.tracker_yaw_noise_deg²) in yaw, or a NaN row with probability
  simulation.tracker_dropout_rate;
- an odometry pose o_k = o_{k−1} ∘ (u_k + ε_k), o_0 = 0, u_k the true increment, ε_k ~
  N(0, diag(σ²)), σ from `odometry_sigmas` (backend.odometry_translation_noise of the
  distance, backend.odometry_rotation_noise_deg_per_m per metre): the drift backends model;
- the time: path length / robot.max_speed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.config import Config
from ugw_slam.core.errors import GeometryError, UgwError
from ugw_slam.core.geometry import Plate, plate_to_world, sensor_position, wrap_angle
from ugw_slam.core.se2 import between, compose
from ugw_slam.estimation.base import odometry_sigmas
from ugw_slam.io.dataset import DatasetMeta, DatasetWriter
from ugw_slam.io.measurement import Measurement
from ugw_slam.physics.excitation import tone_burst
from ugw_slam.physics.material import Material
from ugw_slam.simulation.simulator import PulseEchoSimulator

FloatArray = NDArray[np.float64]
PATHS = ("lawnmower", "explore")


@dataclass(frozen=True)
class SimulatedDataset:
    """What was written: the file, the true plate, poses and sensor positions (world)."""

    path: Path
    plate: Plate
    true_poses: FloatArray      # (N, 3)
    sensor_xy: FloatArray       # (N, 2)
    tracker_poses: FloatArray   # (N, 3), NaN rows where dropped
    odometry: FloatArray        # (N, 3)
    sensor_offset: tuple[float, float]


def true_plate(config: Config) -> Plate:
    """The [plate] rectangle in the world (tracker) frame."""
    p = config.plate
    return Plate.rectangle(p.width, p.height, np.deg2rad(p.angle_deg), (p.x0, p.y0))


def _resample(points: FloatArray, step: float) -> FloatArray:
    """(x, y, heading) every `step` of arc length along a dense polyline of (x, y, heading)
    vertices (heading interpolated, unwrapped, between vertices)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points[:, :2], axis=0).T))])
    at = np.arange(0.0, s[-1] + 1e-9, step)
    heading = np.interp(at, s, np.unwrap(points[:, 2]))
    return np.column_stack([np.interp(at, s, points[:, 0]), np.interp(at, s, points[:, 1]),
                            wrap_angle(heading)])


def lawnmower_sensor_path(width: float, height: float, *, margin: float, spacing: float,
                          step: float) -> FloatArray:
    """Sensor (x, y, heading) in the plate frame: rows along x at y = margin + k·spacing,
    semicircular turns of radius spacing/2 that stay `margin` inside the edges."""
    if not (margin >= 0 and spacing > 0 and step > 0):
        raise GeometryError(f"lawnmower path: need margin ≥ 0, spacing > 0, step > 0; got "
                            f"{margin}, {spacing}, {step}")
    x0, x1 = margin + spacing / 2, width - margin - spacing / 2
    n_rows = int(np.floor((height - 2 * margin) / spacing + 1e-9)) + 1
    if x1 <= x0 or height < 2 * margin:
        raise GeometryError(f"lawnmower path: a {width:g}×{height:g} m plate has no room for "
                            f"rows {margin:g} m from the edges with spacing {spacing:g} m")
    phi = np.linspace(0.0, np.pi, 65)[1:-1]
    r = spacing / 2
    pieces = []
    for k in range(n_rows):
        y = margin + k * spacing
        forward = k % 2 == 0
        a, b = (x0, x1) if forward else (x1, x0)
        pieces.append(np.array([[a, y, 0.0 if forward else np.pi],
                                [b, y, 0.0 if forward else np.pi]]))
        if k + 1 < n_rows:  # turn about (b, y + r); tangent heading φ or π − φ
            side = 1.0 if forward else -1.0
            pieces.append(np.column_stack([b + side * r * np.sin(phi), y + r - r * np.cos(phi),
                                           phi if forward else np.pi - phi]))
    return _resample(np.vstack(pieces), step)


def robot_poses(sensor_path: FloatArray, offset: tuple[float, float]) -> FloatArray:
    """Robot poses whose sensor (pose ∘ offset) follows the path with the path's heading."""
    yaw = sensor_path[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    ox, oy = offset
    return np.column_stack([sensor_path[:, 0] - c * ox + s * oy,
                            sensor_path[:, 1] - s * ox - c * oy, yaw])


def lawnmower_poses(config: Config, *, margin: float, spacing: float,
                    step: float) -> tuple[FloatArray, tuple[float, float]]:
    """True world-frame robot poses of the lawn-mower path and the sensor offset used."""
    p = config.plate
    local = lawnmower_sensor_path(p.width, p.height, margin=margin, spacing=spacing, step=step)
    angle = np.deg2rad(p.angle_deg)
    xy = plate_to_world(local[:, :2], angle, (p.x0, p.y0))
    world = np.column_stack([xy, wrap_angle(local[:, 2] + angle)])
    offset = (config.robot.sensor_offset_x, config.robot.sensor_offset_y)
    return robot_poses(world, offset), offset


def explore_poses(result_json: str | Path) -> tuple[FloatArray, tuple[float, float], Plate]:
    """Particle-robot poses (offset 0, heading along the path) along ``trace.sensor_xy`` of a
    `ugw explore` result.json, and its ``plate_true``."""
    where = str(result_json)
    try:
        data = json.loads(Path(result_json).read_text(encoding="utf-8"))
        xy = np.asarray(data["trace"]["sensor_xy"], dtype=float).reshape(-1, 2)
        plate = Plate(np.asarray(data["plate_true"]["corners"], dtype=float))
    except OSError as exc:
        raise UgwError(f"{where}: cannot read the exploration result ({exc.strerror})") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise UgwError(f"{where}: not a `ugw explore` result.json with trace.sensor_xy and "
                       f"plate_true.corners ({exc})") from None
    if len(xy) < 2 or not np.all(np.isfinite(xy)):
        raise UgwError(f"{where}: trace.sensor_xy needs at least 2 finite positions")
    d = np.diff(xy, axis=0)
    moved = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    # a step without motion keeps the previous heading
    last = np.maximum.accumulate(np.where(moved, np.arange(len(d)), 0))
    heading = np.arctan2(d[last, 1], d[last, 0])
    return np.column_stack([xy, np.concatenate([heading, heading[-1:]])]), (0.0, 0.0), plate


def _odometry(poses: FloatArray, config: Config, rng: np.random.Generator) -> FloatArray:
    """Drifting wheel odometry o_k = o_{k−1} ∘ (u_k + ε_k), o_0 = 0 (module docstring)."""
    out = np.zeros_like(poses)
    for k in range(1, len(poses)):
        u = between(poses[k - 1], poses[k])
        noisy = u + rng.normal(0.0, 1.0, 3) * odometry_sigmas(u, config.backend)
        out[k] = compose(out[k - 1], noisy)
    return out


def _tracker(poses: FloatArray, config: Config, rng: np.random.Generator) -> FloatArray:
    s = config.simulation
    noise = rng.normal(0.0, 1.0, poses.shape) * np.array(
        [s.tracker_position_noise, s.tracker_position_noise,
         np.deg2rad(s.tracker_yaw_noise_deg)])
    out = poses + noise
    out[:, 2] = wrap_angle(out[:, 2])
    out[rng.random(len(poses)) < s.tracker_dropout_rate] = np.nan
    return out


def _truth(config: Config) -> str:
    """The description's words for a true propagation other than the stated plate's
    ('' when only the velocity scale differs, as before these keys existed)."""
    s, words = config.simulation, []
    if s.thickness is not None:
        words.append(f"true thickness {1e3 * s.thickness:g} mm")
    if s.transducer_bandwidth is not None or s.transducer_center_shift != 0.0:
        bw = "flat" if s.transducer_bandwidth is None else f"{s.transducer_bandwidth:g}"
        words.append(f"transducer shift {s.transducer_center_shift:g}, bandwidth {bw}")
    if s.attenuation_db_per_m:
        words.append(f"attenuation {s.attenuation_db_per_m:g} dB/m")
    return "".join(", " + w for w in words)


def simulate_dataset(config: Config, out: str | Path, *, path: str = "lawnmower",
                     margin: float = 0.2, spacing: float = 0.15, step: float | None = None,
                     explore_result: str | Path | None = None,
                     overwrite: bool = False) -> SimulatedDataset:
    """Write a format-v1 file of the simulated run (module docstring) and return its truth.

    Paths: ``lawnmower`` — boustrophedon rows of the sensor along the plate's long side,
    joined by semicircular turns, `margin` from the edges, `spacing` between rows, one
    measurement every `step` of sensor travel, heading along the path. ``explore`` — the
    true sensor positions ``trace.sensor_xy`` of a `ugw explore` run, read from its
    result.json (ugw_slam never imports explorer, so the run is handed over as data), on
    that run's ``plate_true``; heading along the path, recorded as the particle robot
    (sensor offset 0); the records are simulated afresh at those positions with this
    configuration's signal and noise (result.json holds no records).

    `margin`, `spacing` [m] shape the lawn-mower path on the [plate]; `step` defaults to
    explorer.measure_step. `explore_result` is the result.json of the `ugw explore` run whose
    path and plate ``path="explore"`` records.
    """
    if path == "lawnmower":
        poses, offset = lawnmower_poses(config, margin=margin, spacing=spacing,
                                        step=config.explorer.measure_step if step is None
                                        else step)
        plate = true_plate(config)
    elif path == "explore":
        if explore_result is None:
            raise UgwError("--path explore: give the result.json of a `ugw explore` run "
                           "(--explore-result RUN/result.json)")
        poses, offset, plate = explore_poses(explore_result)
    else:
        raise UgwError(f"path {path!r}: expected one of {', '.join(PATHS)}")
    sensor_xy = sensor_position(poses, offset)
    off = ~plate.contains(sensor_xy)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise GeometryError(f"path: sensor position {k} ({sensor_xy[k, 0]:.3f}, "
                            f"{sensor_xy[k, 1]:.3f}) m is off the plate")
    sim_rng, tracker_rng, odo_rng = (np.random.default_rng(s)
                                     for s in np.random.SeedSequence(config.seed).spawn(3))
    tracker = _tracker(poses, config, tracker_rng)
    odometry = _odometry(poses, config, odo_rng)
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(sensor_xy, axis=0).T))])
    times = travelled / config.robot.max_speed
    sig, mat = config.signal, Material.from_config(config.material)
    meta = DatasetMeta(
        sampling_rate=sig.sampling_rate, center_frequency=sig.center_frequency,
        cycles=sig.cycles, plate_thickness=config.plate.thickness, material=config.material.name,
        sensor_offset=(float(offset[0]), float(offset[1])),
        description=(f"ugw simulate-dataset --path {path}: plate corners "
                     f"{np.round(plate.corners, 4).tolist()} m, "
                     f"SNR {config.simulation.snr_db:g} dB, velocity scale "
                     f"{config.simulation.velocity_scale:g}{_truth(config)}, "
                     f"seed {config.seed}"),
        longitudinal_velocity=mat.longitudinal_velocity,
        transverse_velocity=mat.transverse_velocity)
    simulator = PulseEchoSimulator.from_config(config, plate)
    excitation = tone_burst(sig.center_frequency, sig.cycles, sig.sampling_rate)
    with DatasetWriter(out, meta, excitation, n_samples=simulator.model.n_samples,
                       ground_truth_corners=plate.corners, overwrite=overwrite) as writer:
        for k in range(len(poses)):
            z = simulator.measure(sensor_xy[k], sim_rng)
            pose = None if np.isnan(tracker[k]).any() else tracker[k]
            writer.append(Measurement(float(times[k]), z, pose, odometry[k]))
    return SimulatedDataset(Path(out), plate, poses, sensor_xy, tracker, odometry,
                            (float(offset[0]), float(offset[1])))
