"""Trajectory export and accuracy metrics (pure numpy; evo-compatible files, evo not used).

- TUM files: one line `t x y z qx qy qz qw` per pose (seconds, metres; planar pose → z = 0,
  q = (0, 0, sin(yaw/2), cos(yaw/2))), readable by `evo_ape tum ...`.
- ATE: RMSE of the position error after the least-squares SE(2) alignment of the estimated
  onto the true trajectory (Kabsch/Umeyama without scale, as `evo_ape --align`). A SLAM
  estimate anchored only at the start pose has a free global rotation that odometry alone
  fixes (slowly drifting heading), so the aligned ATE measures the trajectory shape and the
  unaligned one (align=False) adds that gauge error.
- Corner error: the largest distance between matched corners of two plates; pass the
  estimate through the trajectory's alignment (`transform_plate`) to compare like with like.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import DatasetError, GeometryError
from ugw_slam.core.geometry import Plate, wrap_angle

FloatArray = NDArray[np.float64]


def _as_poses(poses: ArrayLike, name: str) -> FloatArray:
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise GeometryError(f"{name}: expected finite (N, 3) poses, got shape {p.shape}")
    return p


def write_tum(path: str | Path, times: ArrayLike, poses: ArrayLike) -> None:
    """Write planar poses (N, 3) with time stamps (N,) [s] as a TUM trajectory file."""
    p = _as_poses(poses, "poses")
    t = np.asarray(times, dtype=float)
    if t.shape != (len(p),) or not np.all(np.isfinite(t)):
        raise GeometryError(f"times: expected {len(p)} finite stamps, got shape {t.shape}")
    half = 0.5 * p[:, 2]
    rows = np.column_stack([t, p[:, 0], p[:, 1], np.zeros(len(p)), np.zeros(len(p)),
                            np.zeros(len(p)), np.sin(half), np.cos(half)])
    np.savetxt(path, rows, fmt="%.9f", header="t x y z qx qy qz qw")


def read_tum(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Read a TUM file → (times (N,), planar poses (N, 3)); the yaw is taken about z."""
    try:
        rows = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: not a TUM trajectory file ({exc})") from None
    if rows.shape[1] != 8:
        raise DatasetError(f"{path}: TUM lines need 8 columns, got {rows.shape[1]}")
    qx, qy, qz, qw = rows[:, 4:].T
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return rows[:, 0], np.column_stack([rows[:, 1], rows[:, 2], yaw])


def align_se2(estimate: ArrayLike, reference: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(R (2×2), t (2,)) minimising Σ‖R·p_i + t − q_i‖² over the positions (Kabsch)."""
    a = _as_poses(estimate, "estimate")[:, :2]
    b = _as_poses(reference, "reference")[:, :2]
    if len(a) != len(b) or len(a) < 2:
        raise GeometryError(f"trajectories: need equal lengths ≥ 2, got {len(a)} and {len(b)}")
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((b - mb).T @ (a - ma))
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    return rot, mb - rot @ ma


def transform_poses(poses: ArrayLike, rot: FloatArray, t: FloatArray) -> FloatArray:
    """Apply the planar rigid transform (R, t) to poses (N, 3)."""
    p = _as_poses(poses, "poses")
    angle = float(np.arctan2(rot[1, 0], rot[0, 0]))
    return np.column_stack([p[:, :2] @ rot.T + t, wrap_angle(p[:, 2] + angle)])


def transform_plate(plate: Plate, rot: FloatArray, t: FloatArray) -> Plate:
    """Apply the planar rigid transform (R, t) to a plate's corners."""
    return Plate(plate.corners @ rot.T + t)


def ate_rmse(estimate: ArrayLike, reference: ArrayLike, align: bool = True) -> float:
    """Absolute trajectory error: RMSE of ‖p̂_i − p_i‖ [m], after SE(2) alignment if `align`."""
    est = _as_poses(estimate, "estimate")
    ref = _as_poses(reference, "reference")
    if align:
        est = transform_poses(est, *align_se2(est, ref))
    elif len(est) != len(ref):
        raise GeometryError(f"trajectories: lengths differ ({len(est)} vs {len(ref)})")
    return float(np.sqrt(np.mean(np.sum((est[:, :2] - ref[:, :2]) ** 2, axis=1))))


def max_corner_error(estimate: Plate, truth: Plate) -> float:
    """max_k ‖ĉ_k − c_k‖ [m] under the cyclic corner matching that minimises it (both CCW)."""
    a, b = estimate.corners, truth.corners
    if len(a) != len(b):
        raise GeometryError(f"plates: corner counts differ ({len(a)} vs {len(b)})")
    return float(min(np.max(np.hypot(*(np.roll(a, k, axis=0) - b).T)) for k in range(len(a))))


def trajectory_moved(previous: ArrayLike, current: ArrayLike, tolerance: float) -> bool:
    """True when any of the first len(previous) sensor/robot positions moved by more than
    `tolerance` [m] — the cue to rebuild the maps from the stored measurements."""
    prev = _as_poses(previous, "previous")
    cur = _as_poses(current, "current")
    if len(cur) < len(prev):
        raise GeometryError(f"current: {len(cur)} poses, fewer than previous {len(prev)}")
    shift = np.hypot(*(cur[:len(prev), :2] - prev[:, :2]).T)
    return bool(len(prev) and np.max(shift) > tolerance)


def slam_errors(poses: ArrayLike, true_poses: ArrayLike, plate: Plate | None,
                true_plate: Plate) -> dict[str, float]:
    """ATE and largest corner error [m], SE(2)-aligned ("ate_m", "corner_m": the estimate is
    moved by the trajectory's alignment) and in the world frame ("ate_raw_m",
    "corner_raw_m"); corner errors are inf without a plate estimate."""
    rot, t = align_se2(poses, true_poses)
    return {"ate_m": ate_rmse(poses, true_poses),
            "ate_raw_m": ate_rmse(poses, true_poses, align=False),
            "corner_m": (max_corner_error(transform_plate(plate, rot, t), true_plate)
                         if plate is not None else float("inf")),
            "corner_raw_m": (max_corner_error(plate, true_plate) if plate is not None
                             else float("inf"))}
