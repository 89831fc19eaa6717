"""4×4 rigid transforms shared by the tracker adapters (no OpenCV needed).

T_A_B is the pose of frame B expressed in frame A: a point maps as p_A = T_A_B p_B, and
chains compose left to right, T_A_C = T_A_B · T_B_C.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Matrix = NDArray[np.float64]


def transform(rotation: ArrayLike, translation: ArrayLike) -> Matrix:
    """4×4 homogeneous transform from a 3×3 rotation and a 3-vector."""
    t = np.eye(4)
    t[:3, :3] = np.asarray(rotation, dtype=float)
    t[:3, 3] = np.asarray(translation, dtype=float).reshape(3)
    return t


def planar_transform(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Matrix:
    """T for a frame at (x, y, z) rotated by `yaw` about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return transform([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], [x, y, z])


def invert(t: Matrix) -> Matrix:
    """T⁻¹ of a rigid transform."""
    r = t[:3, :3]
    return transform(r.T, -r.T @ t[:3, 3])


def planar_pose(t: Matrix) -> NDArray[np.float64]:
    """(x, y, yaw) of a transform whose z axis is (close to) the plate normal."""
    return np.array([t[0, 3], t[1, 3], math.atan2(t[1, 0], t[0, 0])])
