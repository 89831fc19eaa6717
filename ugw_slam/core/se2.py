"""SE(2) poses (x, y, yaw): validation, composition x ∘ u and the relative increment.

The unicycle odometry model: a ∘ u = b with u in the robot frame of a; angles wrapped to
(−π, π].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import wrap_angle

FloatArray = NDArray[np.float64]


def as_pose(pose: ArrayLike, name: str = "pose") -> FloatArray:
    """Validate a finite (3,) pose (x, y, yaw)."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise GeometryError(f"{name}: expected finite (x, y, yaw), got {np.asarray(pose).tolist()}")
    return p


def compose(pose: ArrayLike, increment: ArrayLike) -> FloatArray:
    """pose ∘ increment for SE(2) poses (x, y, yaw); the unicycle odometry prediction."""
    x, y, yaw = np.asarray(pose, dtype=float)
    dx, dy, dyaw = np.asarray(increment, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, float(wrap_angle(yaw + dyaw))])


def between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """The increment u with a ∘ u = b (odometry from pose a to pose b, robot frame of a)."""
    xa, ya, yawa = np.asarray(a, dtype=float)
    xb, yb, yawb = np.asarray(b, dtype=float)
    c, s = math.cos(yawa), math.sin(yawa)
    dx, dy = xb - xa, yb - ya
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(yawb - yawa))])
