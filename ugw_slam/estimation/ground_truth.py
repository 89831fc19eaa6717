"""Ground-truth backend: the thesis mode — tracker or simulator poses are used as given."""

from __future__ import annotations

from numpy.typing import ArrayLike

from ugw_slam.core.se2 import compose
from ugw_slam.estimation.base import as_external_pose, as_increment
from ugw_slam.estimation.dead_reckoning import DeadReckoningBackend
from ugw_slam.estimation.echo_model import as_echoes


class GroundTruthBackend(DeadReckoningBackend):
    """x_t = the external pose; where a measurement has none (tracker lost the tag), the
    odometry increment is chained onto the previous pose, as in dead reckoning. Echoes do
    not change poses; the plate is whatever the mapping handed over."""

    name = "ground-truth"

    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        u = as_increment(odometry_increment)
        as_echoes(echo_m)
        ext = as_external_pose(external_pose)
        self._poses.append(ext if ext is not None else compose(self.current_pose(), u))
