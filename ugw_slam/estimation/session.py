"""One SLAM session: a pose backend fed measurement by measurement, and the maps kept on it.

Shared by the exploration loop and `ugw process`. Each measurement gives the backend its
odometry increment and echoes (and a tracker pose where there is one); the maps
(`GatedMaps`) take the measurement at the backend's current sensor position. Then
`follow`:
- seeds the backend's plate landmark with the beamforming rectangle once it is stable
  (`PlateStability`);
- re-seeds it when the rectangle, built at the backend's own poses, has moved away from the
  landmark by more than backend.echo_gate and is stable there (a landmark seeded from a
  ghost edge): a fresh backend is fed the same measurements, seeded where the first was;
- with a backend that estimates the echoes' distance scale κ (the factor graph with
  propagation.online), hears the maps again at its sensor positions with the echoes times κ̂
  whenever κ̂ has moved by more than SCALE_TOLERANCE and half its std, the clearance bound
  taking them times 1 − BOUND_SIGMAS·σ_κ/κ̂ (at least 1 − propagation.online_prior;
  `widen_bound` adds RELAX_STEP to it while it leaves no valid frontier): the waves may
  still be slower than κ̂ says. A κ̂ beyond ±propagation.online_prior of 1 is not
  plausible: the maps keep their scale and the bound its floor;
- rebuilds the maps at the backend's sensor positions, replaying the gate's decisions, when
  the smoothed trajectory has moved by more than backend.rebuild_tolerance or the gate took
  an echo back (`trajectory_moved`).
`finish` maps at the final smoothed poses, so the reported rectangle is the final one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.estimation import make_backend
from ugw_slam.estimation.base import EchoScaleBackend, PlateStability, PoseBackend
from ugw_slam.estimation.calibration import propagation_json
from ugw_slam.estimation.online import RELAX_STEP
from ugw_slam.evaluation.trajectory import max_corner_error, trajectory_moved
from ugw_slam.mapping.gated import GatedMaps

FloatArray = NDArray[np.float64]

#: the maps are heard again when κ̂ has moved by more than this share since they last were
#: (2 mm at 1 m, below the echo's 3 mm std) and by more than SCALE_SIGMAS·σ_κ (the bound
#: holds across BOUND_SIGMAS·σ_κ), or the bound's scale by more than BOUND_TOLERANCE
SCALE_TOLERANCE = 0.002
SCALE_SIGMAS = 0.5
BOUND_TOLERANCE = 0.01
#: the clearance bound holds for waves this many standard deviations of κ slower than κ̂
BOUND_SIGMAS = 2.0


class SlamSession:
    """Backend of kind `config.backend.kind` from `start_pose`, and the maps it keeps.

    `config` carries the backend's noise model and robot.sensor_offset_x/y.
    """

    def __init__(self, config: Config, start_pose: ArrayLike, maps: GatedMaps) -> None:
        self.config = config
        self.kind = config.backend.kind
        self.start_pose = np.array(start_pose, dtype=float)
        self.offset = np.array([config.robot.sensor_offset_x, config.robot.sensor_offset_y])
        self.maps = maps
        self.backend: PoseBackend = make_backend(config, self.start_pose, self.kind)
        self.stability = PlateStability.from_config(config.backend)
        self.reseed_stability = PlateStability.from_config(config.backend)
        self.fed: list[tuple[FloatArray, list[float] | None, FloatArray | None]] = []
        self.seeded_at: int | None = None        # measurement index of the landmark seeding
        self.map_poses: list[FloatArray] = []    # pose each measurement was mapped at
        self.rebuilds = 0
        self.reseeds = 0
        self.rescales = 0
        self.bound_widening = 0.0                # added to the bound's scale by widen_bound

    # -- feeding ------------------------------------------------------------------------
    def add(self, increment: ArrayLike, echoes: list[float] | None,
            external_pose: ArrayLike | None = None) -> FloatArray:
        """One measurement's odometry increment, echoes and tracker pose to the backend;
        returns the current pose estimate (backend pose `index`)."""
        u = np.asarray(increment, dtype=float)
        ext = None if external_pose is None else np.asarray(external_pose, dtype=float)
        self.backend.add(u, echoes, ext)
        self.fed.append((u, echoes, ext))
        return self.backend.current_pose()

    @property
    def index(self) -> int:
        """Backend pose index of the last measurement added."""
        return len(self.fed) - 1

    def sensor_xy(self, pose: ArrayLike | None = None) -> FloatArray:
        """Sensor position of `pose` (default: the backend's current pose)."""
        pose = self.backend.current_pose() if pose is None else pose
        return sensor_position(np.asarray(pose, dtype=float), self.offset)

    def follow(self, pose_estimate: ArrayLike) -> bool:
        """Seed or re-seed the landmark, and rebuild the maps when the smoothed trajectory
        has moved (module docstring); `pose_estimate` is the pose this measurement was mapped
        at. True when the maps were rebuilt."""
        self.map_poses.append(np.asarray(pose_estimate, dtype=float))
        if self.backend.name != "dead-reckoning":
            est = self.maps.mapper.estimate()
            plate = None if est is None else est.plate
            if self.backend.plate() is None:
                if self.stability.update(plate) and plate is not None:
                    self._seed(self.backend, plate)
                    self.seeded_at = self.index
            elif self._needs_reseed(plate):
                self._reseed(plate)
        poses = self.backend.poses()
        if self._rescale(poses):
            return True
        mapped = sensor_position(np.array(self.map_poses), self.offset)
        current = sensor_position(poses, self.offset)
        zeros = np.zeros((len(poses), 1))
        if not self.maps.stale and not trajectory_moved(
                np.hstack([mapped, zeros]), np.hstack([current, zeros]),
                self.config.backend.rebuild_tolerance):
            return False
        if self.rebuild(poses):
            self.rebuilds += 1
            return True
        return False

    def rebuild(self, poses: ArrayLike | None = None) -> bool:
        """The maps rebuilt at the sensor positions of `poses` (default: the backend's);
        False when there is nothing to rebuild or a position is off the grid."""
        poses = self.backend.poses() if poses is None else np.asarray(poses, dtype=float)
        if not self.maps.pose_index:
            return False
        at = sensor_position(poses[np.array(self.maps.pose_index)], self.offset)
        if not self.maps.rebuild(at):
            return False
        self.map_poses = list(poses)
        return True

    def _rescale(self, poses: FloatArray) -> bool:
        """The maps heard again with the backend's κ̂ at `poses` (module docstring); True when
        they were."""
        estimate = self.echo_scale()
        if estimate is None or not self.maps.pose_index:
            return False
        kappa, sigma = estimate
        prior = self.config.propagation.online_prior
        if abs(kappa - 1.0) > prior:   # implausible (a landmark on wrong echoes): the maps
            kappa, narrowed = self.maps.distance_scale, 1.0 - prior   # keep their scale
        else:
            narrowed = max(1.0 - prior, 1.0 - BOUND_SIGMAS * sigma / kappa)
        bound = min(1.0, narrowed + self.bound_widening)
        moved = abs(kappa / self.maps.distance_scale - 1.0)
        if (moved <= max(SCALE_TOLERANCE, SCALE_SIGMAS * sigma / kappa)
                and abs(bound - self.maps.bound_scale) <= BOUND_TOLERANCE):
            return False
        at = sensor_position(poses[np.array(self.maps.pose_index)], self.offset)
        if not self.maps.reheard(self.maps.received, bound, kappa, at):
            return False
        self.map_poses = list(poses)
        self.rescales += 1
        return True

    def widen_bound(self) -> bool:
        """The clearance bound's scale RELAX_STEP wider, the maps heard again under it; False
        when the bound is not narrowed (no κ, or at 1 already)."""
        if self.echo_scale() is None or self.maps.bound_scale >= 1.0:
            return False
        self.bound_widening += RELAX_STEP
        return self._rescale(self.backend.poses())

    def echo_scale(self) -> tuple[float, float] | None:
        """The backend's (κ̂, σ_κ), None when it does not estimate κ."""
        if isinstance(self.backend, EchoScaleBackend):
            return self.backend.echo_scale()
        return None

    def echo_scale_report(self) -> dict[str, Any]:
        """result.json's `propagation` of a run whose backend estimated κ: the model the
        records were sensed with, its distance scale κ̂ ± σ_κ (`distance_scale`) and the A0
        group velocity it implies, c_g = κ̂ · c_g(model) ± σ_κ · c_g(model) (a velocity error
        scales every distance alike); `online` says how often the maps were heard again."""
        estimate = self.echo_scale()
        if estimate is None:
            raise ValueError("echo_scale_report: the session's backend does not estimate κ")
        kappa, sigma = estimate
        out = propagation_json(self.config, None)
        cg = out["a0_group_velocity_m_s"]
        out.update({"a0_group_velocity_m_s": kappa * cg,
                    "a0_group_velocity_sigma_m_s": sigma * cg,
                    "distance_scale": kappa, "distance_scale_sigma": sigma})
        out["online"] = {"skipped_because": None, "method": "factor-graph distance scale",
                         "bound_scale": self.maps.bound_scale, "rescales": self.rescales,
                         "maps_distance_scale": self.maps.distance_scale}
        return out

    def finish(self) -> None:
        """Map at the final smoothed poses (during the run the maps follow the trajectory
        only when it moved by more than backend.rebuild_tolerance)."""
        self.rebuild()

    # -- the landmark -------------------------------------------------------------------
    def _needs_reseed(self, plate: Plate | None) -> bool:
        """The mapper's rectangle has moved more than backend.echo_gate from the landmark
        and is stable there."""
        landmark = self.backend.plate()
        if plate is None or landmark is None:
            self.reseed_stability.update(None)
            return False
        if max_corner_error(plate, landmark) <= self.config.backend.echo_gate:
            self.reseed_stability.update(None)
            return False
        return self.reseed_stability.update(plate)

    def _reseed(self, plate: Plate) -> None:
        """A fresh backend fed the same measurements, seeded with `plate` where the landmark
        was first seeded, as if that rectangle had been known then."""
        backend = make_backend(self.config, self.start_pose, self.kind)
        for k, (u, echoes, ext) in enumerate(self.fed):
            backend.add(u, echoes, ext)
            if k == self.seeded_at:
                self._seed(backend, plate)
        self.backend = backend
        self.reseed_stability.update(None)
        self.reseeds += 1

    def _seed(self, backend: PoseBackend, plate: Plate) -> None:
        """The landmark from the maps' rectangle, which took the echoes times the maps'
        distance scale: a backend that estimates κ associates the stored echoes at it."""
        if isinstance(backend, EchoScaleBackend):
            backend.initialize_plate(plate, self.maps.distance_scale)
        else:
            backend.initialize_plate(plate)

    # -- reading ------------------------------------------------------------------------
    def poses(self) -> FloatArray:
        return self.backend.poses()

    def current_pose(self) -> FloatArray:
        return self.backend.current_pose()

    def plate(self) -> Plate | None:
        """The backend's plate landmark (None before it is seeded)."""
        return self.backend.plate()
