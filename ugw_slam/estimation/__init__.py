"""Pose backends: ground truth (thesis mode), dead reckoning (no-SLAM reference),
factor graph (gtsam iSAM2) and EKF (filterpy). gtsam is imported only when a factor-graph
backend is made, so this package imports without it."""

from __future__ import annotations

from numpy.typing import ArrayLike

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.estimation.base import PoseBackend

BACKENDS = ("ground-truth", "dead-reckoning", "factor-graph", "ekf")


def make_backend(config: Config, initial_pose: ArrayLike = (0.0, 0.0, 0.0),
                 kind: str | None = None) -> PoseBackend:
    """The backend `kind` (default config.backend.kind) starting at `initial_pose`."""
    kind = config.backend.kind if kind is None else kind
    if kind == "ground-truth":
        from ugw_slam.estimation.ground_truth import GroundTruthBackend
        return GroundTruthBackend(initial_pose)
    if kind == "dead-reckoning":
        from ugw_slam.estimation.dead_reckoning import DeadReckoningBackend
        return DeadReckoningBackend(initial_pose)
    if kind == "factor-graph":
        from ugw_slam.estimation.factor_graph import FactorGraphBackend
        return FactorGraphBackend.from_config(config, initial_pose)
    if kind == "ekf":
        from ugw_slam.estimation.ekf import EKFBackend
        return EKFBackend.from_config(config, initial_pose)
    raise ConfigError(f"backend.kind: must be one of {', '.join(BACKENDS)}; got {kind!r}")


__all__ = ["BACKENDS", "PoseBackend", "make_backend"]
