"""Pose backends: ground truth (thesis mode), dead reckoning (no-SLAM reference),
factor graph (gtsam iSAM2) and EKF (filterpy). gtsam is imported only when a factor-graph
backend is made, so this package imports without it."""

from __future__ import annotations

from numpy.typing import ArrayLike

from ugw_slam.core.config import Config
from ugw_slam.core.registry import Registry
from ugw_slam.estimation.base import PoseBackend

#: the backends backend.kind may name; each is built by ``factory(config, initial_pose)``.
#: The factories import their backend's module, so gtsam and filterpy load only when used.
BACKEND_REGISTRY: Registry[PoseBackend] = Registry("backend", "backend.kind")


@BACKEND_REGISTRY.register("ground-truth")
def ground_truth(config: Config, initial_pose: ArrayLike) -> PoseBackend:
    """The tracker poses as they are (the thesis)."""
    from ugw_slam.estimation.ground_truth import GroundTruthBackend
    return GroundTruthBackend(initial_pose)


@BACKEND_REGISTRY.register("dead-reckoning")
def dead_reckoning(config: Config, initial_pose: ArrayLike) -> PoseBackend:
    """Integrated odometry, no correction (the no-SLAM reference)."""
    from ugw_slam.estimation.dead_reckoning import DeadReckoningBackend
    return DeadReckoningBackend(initial_pose)


@BACKEND_REGISTRY.register("factor-graph")
def factor_graph(config: Config, initial_pose: ArrayLike) -> PoseBackend:
    """Poses and plate in a gtsam iSAM2 factor graph."""
    from ugw_slam.estimation.factor_graph import FactorGraphBackend
    return FactorGraphBackend.from_config(config, initial_pose)


@BACKEND_REGISTRY.register("ekf")
def ekf(config: Config, initial_pose: ArrayLike) -> PoseBackend:
    """An extended Kalman filter over pose and plate (filterpy)."""
    from ugw_slam.estimation.ekf import EKFBackend
    return EKFBackend.from_config(config, initial_pose)


#: the registered backend names, in registration order
BACKENDS = BACKEND_REGISTRY.names()


def make_backend(config: Config, initial_pose: ArrayLike = (0.0, 0.0, 0.0),
                 kind: str | None = None) -> PoseBackend:
    """The backend `kind` (default config.backend.kind) starting at `initial_pose`."""
    kind = config.backend.kind if kind is None else kind
    return BACKEND_REGISTRY.get(kind).factory(config, initial_pose)


__all__ = ["BACKENDS", "BACKEND_REGISTRY", "PoseBackend", "make_backend"]
