"""The two localizers: the external tracker (ground truth, the thesis) and a SLAM session.

- `TrackerLocalizer`: the tracker's sensor position (an AR tag gives the yaw with it),
  checked by the safeguard for LOST readings and jumps; such a position is not mapped (nor
  one that re-set the anchor), and the belief is then where the drive commands since the
  last accepted reading put the sensor (`Safeguard.predicted`).
- `SlamLocalizer`: the odometry increment and the echoes of each measurement go to a
  `SlamSession` (ugw_slam.estimation.session), whose current pose is the belief; the maps
  follow the smoothed trajectory (`SlamSession.follow`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from explorer.engine.parts import Fix
from explorer.engine.safeguard import Safeguard
from ugw_slam.core.geometry import robot_position
from ugw_slam.estimation.base import heard_echoes
from ugw_slam.estimation.session import SlamSession
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

STOP_OFF_GRID = "estimate_off_grid"


class Tracker(Protocol):
    """An external pose tracker (AR tags, motion capture, or the simulated one)."""

    def sensor_xy(self) -> FloatArray:
        """Tracked sensor position; NaN when the tracker has LOST the robot."""
        ...

    def heading(self) -> float:
        """Tracked robot heading [rad]."""
        ...


class Odometry(Protocol):
    """Wheel odometry: the pose increment since the previous call (robot frame)."""

    def increment(self) -> FloatArray:
        ...


class TrackerLocalizer:
    """Ground-truth poses: the tracker, as the safeguard lets it through; a refused reading
    leaves the safeguard's prediction from the drive commands."""

    def __init__(self, tracker: Tracker, safeguard: Safeguard, start_xy: FloatArray) -> None:
        self.tracker = tracker
        self.safeguard = safeguard
        self.sensor_xy = np.asarray(start_xy, dtype=float)

    def locate(self, observation: EchoObservation | None, travelled: float) -> Fix:
        tracked = self.safeguard.check_pose(self.tracker.sensor_xy(), travelled)
        self.sensor_xy = tracked if tracked is not None else self.safeguard.predicted
        return Fix(self.sensor_xy,
                   mappable=tracked is not None and not self.safeguard.reanchored)

    def heading(self) -> float:
        return float(self.tracker.heading())

    def follow(self) -> bool:
        return False

    def finish(self) -> None:
        return None

    def widen_bound(self) -> bool:
        return False


class SlamLocalizer:
    """Poses of a SLAM session fed by wheel odometry and the echoes (`further`: the second
    echo too), and with a `tracker` the tracked pose on measurements 0, `fix_every`,
    2·`fix_every`, … (one the tracker has lost is skipped); a belief the maps could not
    grow to hold (`PlateMapper.within_reach`) → stop."""

    def __init__(self, session: SlamSession, odometry: Odometry, mapper: PlateMapper,
                 further: bool, tracker: Tracker | None = None, fix_every: int = 0) -> None:
        self.session = session
        self.odometry = odometry
        self.mapper = mapper
        self.further = further
        self.tracker = tracker if fix_every > 0 else None
        self.fix_every = fix_every
        self.fixes = 0
        self.pose = session.current_pose()
        self.sensor_xy = session.sensor_xy(self.pose)

    def locate(self, observation: EchoObservation | None, travelled: float) -> Fix:
        """Every detected echo goes to the backend: its own association, gate and robust
        kernel judge it (docs/decisions.md, "SLAM session")."""
        pose = self.session.add(self.odometry.increment(),
                                heard_echoes(observation, self.further), self._fix())
        self._believe(pose)
        if not self.mapper.within_reach(self.sensor_xy):
            return Fix(self.sensor_xy, stop=STOP_OFF_GRID)
        return Fix(self.sensor_xy, pose_index=self.session.index)

    def _fix(self) -> FloatArray | None:
        """The tracked robot pose (x, y, yaw) when this measurement is due one, else None."""
        if self.tracker is None or (self.session.index + 1) % self.fix_every:
            return None
        xy, yaw = np.asarray(self.tracker.sensor_xy(), dtype=float), self.tracker.heading()
        if not (np.all(np.isfinite(xy)) and np.isfinite(yaw)):
            return None
        self.fixes += 1
        return np.array([*robot_position(xy, yaw, self.session.offset), yaw])

    def _believe(self, pose: FloatArray) -> None:
        self.pose = np.asarray(pose, dtype=float)
        self.sensor_xy = self.session.sensor_xy(self.pose)

    def heading(self) -> float:
        return float(self.session.current_pose()[2])

    def follow(self) -> bool:
        if not self.session.follow(self.pose):
            return False
        self._believe(self.session.poses()[-1])
        return True

    def finish(self) -> None:
        self.session.finish()

    def widen_bound(self) -> bool:
        return self.session.widen_bound()
