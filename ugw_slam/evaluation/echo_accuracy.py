"""First-echo accuracy in simulation: how well the detectors find d*, and outliers that spoil it.

- `detector_accuracy`: every detector of `DETECTORS` on pulse-echo records simulated at
  random sensor positions on the configured plate, at least `margin` from every edge; the
  error of d* against the true nearest-edge distance (scripts/echo_accuracy.py prints it).
- `OutlierPipeline`: a sensing pipeline whose first echoes, and on separate draws its second
  echoes, are replaced by a share `rate` of outliers uniform in OUTLIER_RANGE (the
  ``--outliers`` of scripts/slam_accuracy.py); the echo gate and the pose backend see them
  like any echo.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ugw_slam.core.config import Config
from ugw_slam.sensing.observation import EchoObservation
from ugw_slam.sensing.pipeline import DETECTORS, SensingPipeline
from ugw_slam.simulation.simulator import PulseEchoSimulator

#: range [m] of the uniform echo outliers of `OutlierPipeline`
OUTLIER_RANGE = (0.1, 1.5)


def detector_accuracy(config: Config, positions: int, seed: int,
                      margin: float = 0.15) -> list[dict[str, Any]]:
    """Per-detector error statistics of d* against the true nearest-edge distance, over
    `positions` records at uniform positions at least `margin` inside the plate (seeded)."""
    rng = np.random.default_rng(seed)
    sim = PulseEchoSimulator.from_config(config)
    w, h = config.plate.width, config.plate.height
    local = np.column_stack([rng.uniform(margin, w - margin, positions),
                             rng.uniform(margin, h - margin, positions)])
    a = np.deg2rad(config.plate.angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    world = local @ rot.T + np.array([config.plate.x0, config.plate.y0])
    signals = [sim.measure(p, rng) for p in world]
    truth = np.array([sim.nearest_edge_distance(p) for p in world])
    rows = []
    for name in DETECTORS:
        pipe = SensingPipeline.from_config(config, detector=name)
        est = np.array([np.nan if (d := pipe.process(z).first_echo) is None else d
                        for z in signals])
        err = np.abs(est - truth)
        err_or_inf = np.where(np.isnan(err), np.inf, err)
        rows.append({"detector": name, "default": name == config.sensing.detector,
                     "median_abs_error_m": float(np.median(err_or_inf)),
                     "share_within_3cm": float(np.mean(err_or_inf <= 0.03)),
                     "share_no_echo": float(np.mean(np.isnan(est))),
                     "positions": positions, "seed": seed,
                     "sampling_rate": config.signal.sampling_rate})
    return rows


class OutlierPipeline:
    """The sensing pipeline with a share `rate` of its first echoes (where one was detected)
    replaced by a uniform draw from OUTLIER_RANGE, and on its own draw the same share of the
    second echoes (the further echo the backend hears with backend.further_echoes).
    `replaced` counts the first echoes replaced."""

    def __init__(self, pipeline: Any, rate: float, rng: np.random.Generator) -> None:
        self.pipeline, self.rate, self.rng = pipeline, rate, rng
        self.replaced = 0

    def _draw(self, echo: float) -> tuple[float, bool]:
        if self.rng.random() < self.rate:
            return float(self.rng.uniform(*OUTLIER_RANGE)), True
        return echo, False

    def process(self, signal: ArrayLike) -> EchoObservation:
        obs = self.pipeline.process(signal)
        if obs.first_echo is None:
            return obs
        first, hit = self._draw(obs.first_echo)
        self.replaced += hit
        further = obs.further_echoes
        if further:
            further = (self._draw(further[0])[0], *further[1:])
        return dataclasses.replace(obs, first_echo=first, further_echoes=further)
