"""Synthetic echo observations for the mapping tests (independent of the simulator).

The envelope is a sum of Gaussian bumps at the true distances to every edge line, weaker
bumps at the corner distances (second-order-like), plus uniform noise.
"""

from __future__ import annotations

import numpy as np

from ugw_slam.core.geometry import Plate, plate_to_world
from ugw_slam.sensing.observation import EchoObservation

R_GRID = np.arange(0.0, 2.0 + 1e-9, 0.005)


def synthetic_observation(plate: Plate, p: np.ndarray, rng: np.random.Generator, *,
                          width: float = 0.01, noise: float = 0.05,
                          first_echo: float | None = None) -> EchoObservation:
    d = plate.edge_distances(p)[0]
    corners = np.hypot(*(plate.corners - p).T)
    env = np.zeros_like(R_GRID)
    for dk in d:
        env += 0.8 * np.exp(-0.5 * ((R_GRID - dk) / width) ** 2)
    for dk in corners:
        env += 0.2 * np.exp(-0.5 * ((R_GRID - dk) / width) ** 2)
    env += noise * rng.random(R_GRID.size)
    echo = float(d.min()) if first_echo is None else first_echo
    return EchoObservation(R_GRID, env, env, echo)


def lawnmower_world(width: float, height: float, angle_deg: float, origin: tuple[float, float],
                    *, margin: float = 0.2, step: float = 0.1, lane: float = 0.2) -> np.ndarray:
    xs = np.arange(margin, width - margin + 1e-9, step)
    ys = np.arange(margin, height - margin + 1e-9, lane)
    local = np.array([[x, y] for i, y in enumerate(ys)
                      for x in (xs if i % 2 == 0 else xs[::-1])])
    return plate_to_world(local, np.deg2rad(angle_deg), origin)
