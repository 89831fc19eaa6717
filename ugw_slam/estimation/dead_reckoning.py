"""Dead reckoning: odometry integration only, x_t = x_{t−1} ∘ u_t — the no-SLAM reference."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.core.geometry import Plate
from ugw_slam.core.se2 import as_pose, compose
from ugw_slam.estimation.base import FloatArray, as_external_pose, as_increment
from ugw_slam.estimation.echo_model import as_echoes


class DeadReckoningBackend:
    """Chains the odometry increments from the start pose; echoes and external poses are
    validated and ignored. The plate is whatever the mapping handed over."""

    name = "dead-reckoning"

    def __init__(self, initial_pose: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self._start = as_pose(initial_pose, "initial_pose")
        self._poses: list[FloatArray] = []
        self._plate: Plate | None = None

    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        u = as_increment(odometry_increment)
        as_echoes(echo_m)
        as_external_pose(external_pose)
        self._poses.append(compose(self.current_pose(), u))

    def poses(self) -> FloatArray:
        return np.array(self._poses).reshape(-1, 3)

    def current_pose(self) -> FloatArray:
        return (self._poses[-1] if self._poses else self._start).copy()

    def plate(self) -> Plate | None:
        return self._plate

    def initialize_plate(self, plate: Plate) -> None:
        self._plate = plate
