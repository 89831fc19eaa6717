"""Ground-truth backend: the thesis mode — tracker or simulator poses are used as given."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.backends.base import FloatArray, as_external_pose, as_increment
from ugw_slam.backends.echo_model import as_echoes, as_pose, compose
from ugw_slam.geometry import Plate


class GroundTruthBackend:
    """x_t = the external pose; where a measurement has none (tracker lost the tag), the
    odometry increment is chained onto the previous pose. Echoes do not change poses; the
    plate is whatever the mapping handed over."""

    name = "ground-truth"

    def __init__(self, initial_pose: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self._start = as_pose(initial_pose, "initial_pose")
        self._poses: list[FloatArray] = []
        self._plate: Plate | None = None

    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        u = as_increment(odometry_increment)
        as_echoes(echo_m)
        ext = as_external_pose(external_pose)
        self._poses.append(ext if ext is not None else compose(self.current_pose(), u))

    def poses(self) -> FloatArray:
        return np.array(self._poses).reshape(-1, 3)

    def current_pose(self) -> FloatArray:
        return (self._poses[-1] if self._poses else self._start).copy()

    def plate(self) -> Plate | None:
        return self._plate

    def initialize_plate(self, plate: Plate) -> None:
        self._plate = plate
