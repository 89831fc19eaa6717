"""Factor-graph SLAM backend: gtsam iSAM2 over Pose2 poses, one rectangle landmark and the
run's odometry bias, and with online propagation the echoes' distance scale.

Variables: x_i (Pose2) per measurement; the landmark m = (θ0, r0, r1, r2, r3) (Vector5), edge
k the line (r_k, θ0 + kπ/2) with outward normal (eq. 3.5, docs/dataset-format.md); the odometry bias
β = (scale s, heading drift ω [rad/m]) (Vector2, odometry_model.py). Factors (factors.py):
Pose2 priors on the first pose (start ∘ first increment) and on every external (AR-tag /
tracker) pose; per increment a biased odometry factor on (x_{i−1}, x_i, β), std from
`odometry_sigmas`, and one prior N(0, diag(bias_scale_sigma, bias_heading_sigma_deg_per_m)²)
on β (BetweenFactorPose2 with backend.odometry_bias false); with `echo_scale_sigma` the
echoes' distance scale κ (Vector1: true distance = κ · the stated model's) with a prior
N(1, σ_κ²), on which every echo-range factor then depends ((r_k − (x_i ∘ o)·n_k)/κ − d, first
echoes only); a prior on m from the first
`initialize_plate`; echo-range factors r_k − (x_i ∘ o)·n_k − d with a robust kernel
(backend.robust_kernel, Cauchy by default), associated by `echo_model.associate` and gated
per edge by |h_k − d| ≤ echo_gate + gate_sigmas·σ(r_k), σ(r_k) from the landmark's marginal;
echoes before the landmark are attached at initialisation. Only the start prior, odometry and
external poses fix the world frame. Design, noise values, relinearisation: docs/decisions.md.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.core.config import BackendConfig, Config
from ugw_slam.core.geometry import Plate, sensor_position
from ugw_slam.core.se2 import as_pose, compose
from ugw_slam.estimation.base import (
    FloatArray,
    as_external_pose,
    as_increment,
    as_offset,
    odometry_sigmas,
)
from ugw_slam.estimation.echo_model import (
    as_echoes,
    associate,
    plate_prior_sigmas,
    rectangle_params,
    rectangle_plate,
    seen_edges,
)
from ugw_slam.estimation.factors import (
    biased_odometry_factor,
    echo_range_factor,
    scaled_echo_range_factor,
)
from ugw_slam.estimation.odometry_model import correct_increment

PLATE_KEY = gtsam.symbol("l", 0)
BIAS_KEY = gtsam.symbol("b", 0)
SCALE_KEY = gtsam.symbol("k", 0)
#: iSAM2 relinearisation threshold of the odometry scale bias; the heading drift enters the
#: odometry residual linearly and is never relinearised (each relinearisation of the bias
#: relinearises every odometry factor)
BIAS_RELINEARIZE_SCALE = 0.01
#: … and of the echoes' distance scale κ: a 0.1 % change moves a 1 m echo by 1 mm
SCALE_RELINEARIZE = 0.001


def pose_key(i: int) -> int:
    return gtsam.symbol("x", i)


def _pose2(p: FloatArray) -> gtsam.Pose2:
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def _array(p: gtsam.Pose2) -> FloatArray:
    return np.array([p.x(), p.y(), p.theta()])


class FactorGraphBackend:
    """iSAM2 smoother; `poses()` are the smoothed x_1..t, `plate()` the landmark estimate."""

    name = "factor-graph"

    def __init__(self, config: BackendConfig, sensor_offset: ArrayLike = (0.0, 0.0),
                 initial_pose: ArrayLike = (0.0, 0.0, 0.0), robust: bool = True,
                 echo_scale_sigma: float | None = None) -> None:
        self.config = config
        self.echo_scale_sigma = echo_scale_sigma
        self.offset = as_offset(sensor_offset)
        self._start = as_pose(initial_pose, "initial_pose")
        params = gtsam.ISAM2Params()
        # The echo residual is linear in r_k, so only θ0 of the landmark ever needs
        # relinearising; relinearising the landmark re-eliminates every clique (it is in all).
        thresholds = gtsam.ISAM2ThresholdMap()
        thresholds.insert(("x", np.full(3, config.relinearize_threshold)))
        thresholds.insert(("l", np.array([math.radians(config.relinearize_plate_theta_deg)]
                                         + [1e9] * 4)))
        thresholds.insert(("b", np.array([BIAS_RELINEARIZE_SCALE, 1e9])))
        # linear in κ, but the robust kernel weighs each echo at the linearisation point
        thresholds.insert(("k", np.array([SCALE_RELINEARIZE])))
        params.setRelinearizeThreshold(thresholds)
        params.relinearizeSkip = config.relinearize_skip
        self._isam = gtsam.ISAM2(params)
        base = gtsam.noiseModel.Isotropic.Sigma(1, config.echo_range_sigma)
        kernel = (gtsam.noiseModel.mEstimator.Huber if config.robust_kernel == "huber"
                  else gtsam.noiseModel.mEstimator.Cauchy)
        self._echo_noise = (gtsam.noiseModel.Robust.Create(kernel.Create(config.huber_k), base)
                            if robust else base)
        self._initial_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(
            [config.initial_pose_sigma, config.initial_pose_sigma,
             math.radians(config.initial_yaw_sigma_deg)]))
        self._external_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(
            [config.external_pose_sigma, config.external_pose_sigma,
             math.radians(config.external_yaw_sigma_deg)]))
        self._bias_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(
            [config.bias_scale_sigma, math.radians(config.bias_heading_sigma_deg_per_m)]))
        self._n = 0
        self._pending: list[tuple[int, FloatArray]] = []
        self._has_plate = False
        self._poses_cache: FloatArray | None = None
        self.echoes_used = 0
        self.echoes_rejected = 0

    @classmethod
    def from_config(cls, config: Config, initial_pose: ArrayLike = (0.0, 0.0, 0.0),
                    robust: bool = True) -> FactorGraphBackend:
        """Backend section for the noise, robot section for the sensor offset; with
        propagation.online the distance scale κ with σ_κ = propagation.online_prior."""
        p = config.propagation
        return cls(config.backend, (config.robot.sensor_offset_x, config.robot.sensor_offset_y),
                   initial_pose, robust, p.online_prior if p.online else None)

    # -- measurements ---------------------------------------------------------------
    def add(self, odometry_increment: ArrayLike, echo_m: float | ArrayLike | None,
            external_pose: ArrayLike | None = None) -> None:
        u = as_increment(odometry_increment)
        echoes = as_echoes(echo_m)
        ext = as_external_pose(external_pose)
        i, key = self._n, pose_key(self._n)
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        bias = self.odometry_bias()
        guess = compose(self.current_pose(), u if bias is None else correct_increment(u, bias))
        if i == 0:
            graph.add(gtsam.PriorFactorPose2(key, _pose2(guess), self._initial_noise))
            if self.config.odometry_bias:
                graph.add(gtsam.PriorFactorVector(BIAS_KEY, np.zeros(2), self._bias_noise))
                values.insert(BIAS_KEY, np.zeros(2))
            if self.echo_scale_sigma is not None:
                graph.add(gtsam.PriorFactorVector(SCALE_KEY, np.ones(1),
                                                  gtsam.noiseModel.Isotropic.Sigma(
                                                      1, self.echo_scale_sigma)))
                values.insert(SCALE_KEY, np.ones(1))
        else:
            noise = gtsam.noiseModel.Diagonal.Sigmas(odometry_sigmas(u, self.config))
            if self.config.odometry_bias:
                graph.add(biased_odometry_factor(pose_key(i - 1), key, BIAS_KEY, u, noise))
            else:
                graph.add(gtsam.BetweenFactorPose2(pose_key(i - 1), key, _pose2(u), noise))
        if ext is not None:
            graph.add(gtsam.PriorFactorPose2(key, _pose2(ext), self._external_noise))
            guess = ext
        if self._has_plate and len(echoes):
            self._add_echo_factors(graph, i, guess, self._plate_params(), echoes,
                                   self._edge_gates())
        elif len(echoes):
            self._pending.append((i, echoes))
        values.insert(key, _pose2(guess))
        self._isam.update(graph, values)
        self._n += 1
        self._poses_cache = None

    def initialize_plate(self, plate: Plate, echo_scale: float | None = None) -> None:
        """Insert the landmark with a prior at `plate` (a rectangle) and attach the stored
        echoes, associated at the distance scale `echo_scale` the rectangle was estimated
        with (default: the current κ̂; before the landmark nothing has informed κ). Only the
        first call counts: later rectangle estimates are built from the backend's own poses
        and would count the same echoes twice."""
        if self._has_plate:
            return
        m0 = rectangle_params(plate)
        cfg = self.config
        poses = self.poses()
        kappa = self._scale() if echo_scale is None else float(echo_scale)
        index = [i for i, _ in self._pending]
        seen = seen_edges(sensor_position(poses[index], self.offset).reshape(-1, 2),
                          [kappa * e[0] for _, e in self._pending], m0, cfg.echo_gate,
                          cfg.seen_edge_echoes)
        sigmas = plate_prior_sigmas(seen, cfg.plate_prior_theta_sigma_deg,
                                    cfg.plate_prior_sigma, cfg.unseen_edge_sigma)
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.PriorFactorVector(PLATE_KEY, m0,
                                          gtsam.noiseModel.Diagonal.Sigmas(sigmas)))
        gates = cfg.echo_gate + cfg.gate_sigmas * sigmas[1:]
        for i, echoes in self._pending:
            self._add_echo_factors(graph, i, poses[i], m0, echoes, gates, kappa)
        self._pending = []
        values = gtsam.Values()
        values.insert(PLATE_KEY, m0)
        self._isam.update(graph, values)
        self._isam.update()  # a second Gauss-Newton step after the large correction
        self._has_plate = True
        self._poses_cache = None

    def _edge_gates(self) -> FloatArray:
        """echo_gate + gate_sigmas·σ(r_k) from the landmark marginal."""
        var = np.diag(self._isam.marginalCovariance(PLATE_KEY))[1:]
        return self.config.echo_gate + self.config.gate_sigmas * np.sqrt(var)

    def _add_echo_factors(self, graph: gtsam.NonlinearFactorGraph, i: int, pose: FloatArray,
                          m: FloatArray, echoes: FloatArray, gates: FloatArray,
                          kappa: float | None = None) -> None:
        """Echo-range factors of measurement i, associated at distance scale `kappa`
        (default: the current κ̂); with κ estimated, of the first echo only (further echoes
        made the corners worse: docs/decisions.md, "the echoes' distance scale")."""
        cfg = self.config
        kappa = self._scale() if kappa is None else kappa
        further = cfg.further_echoes and self.echo_scale_sigma is None
        pairs = associate(sensor_position(pose, self.offset), m, kappa * echoes, gates,
                          further, cfg.missed_echo_gate, cfg.further_echo_gate)
        for edge, d in pairs:
            if self.echo_scale_sigma is None:
                graph.add(echo_range_factor(pose_key(i), PLATE_KEY, d, edge, self.offset,
                                            self._echo_noise))
            else:
                graph.add(scaled_echo_range_factor(pose_key(i), PLATE_KEY, SCALE_KEY,
                                                   d / kappa, edge, self.offset,
                                                   self._echo_noise))
        self.echoes_used += len(pairs)
        self.echoes_rejected += len(echoes) - len(pairs)

    # -- estimates ------------------------------------------------------------------
    def poses(self) -> FloatArray:
        if self._poses_cache is None:
            if self._n == 0:
                self._poses_cache = np.zeros((0, 3))
            else:
                self._poses_cache = np.asarray(
                    gtsam.utilities.extractPose2(self._isam.calculateEstimate()), dtype=float)
        return self._poses_cache.copy()

    def current_pose(self) -> FloatArray:
        if self._n == 0:
            return self._start.copy()
        return _array(self._isam.calculateEstimatePose2(pose_key(self._n - 1)))

    def odometry_bias(self) -> FloatArray | None:
        """Estimated odometry bias (scale [-], heading drift [rad/m]); None when not modelled
        (backend.odometry_bias false) or before the first measurement."""
        if not (self.config.odometry_bias and self._n):
            return None
        return np.asarray(self._isam.calculateEstimateVector(BIAS_KEY), dtype=float)

    def echo_scale(self) -> tuple[float, float] | None:
        """Estimated distance scale κ of the echoes and its marginal std; None when not
        modelled or before the first measurement."""
        if self.echo_scale_sigma is None or not self._n:
            return None
        var = float(self._isam.marginalCovariance(SCALE_KEY)[0, 0])
        return self._scale(), math.sqrt(max(var, 0.0))

    def _scale(self) -> float:
        if self.echo_scale_sigma is None or not self._n:
            return 1.0
        return float(self._isam.calculateEstimateVector(SCALE_KEY)[0])

    def _plate_params(self) -> FloatArray:
        return np.asarray(self._isam.calculateEstimateVector(PLATE_KEY), dtype=float)

    def plate(self) -> Plate | None:
        return rectangle_plate(self._plate_params()) if self._has_plate else None
