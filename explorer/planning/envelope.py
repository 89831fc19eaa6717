"""The safety envelope, checked before the robot moves: plate, start and given goals.

On the stated plate (config.plate, plate frame: x along the bottom edge from the
bottom-left corner), the sensor must stay at least the safety margin m
(`explorer.planning.planner.safety_margin`) from every edge. A frontier point is valid
only where its echo disk has radius ≥ ρ (explorer.rho), so exploration needs the area at
least max(m, ρ) from every edge to be one measurement step Δ wide: a side shorter than
2·max(m, ρ) + Δ is refused. The robot's rotation centre lies |o| (robot.sensor_offset)
behind the sensor, so a side shorter than m + |o| cannot hold the robot either. A start or
a goal closer than m to an edge is refused. Each refusal is one ConfigError line with the
numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from explorer.planning.planner import safety_margin
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate


@dataclass(frozen=True)
class SafetyEnvelope:
    """The margin m, the validity threshold ρ, the step Δ and the sensor offset |o| [m]."""

    width: float
    height: float
    margin: float
    rho: float
    step: float
    offset: float

    @classmethod
    def from_config(cls, config: Config, sensor_offset: ArrayLike | None = None
                    ) -> SafetyEnvelope:
        """The envelope of config.plate; `sensor_offset` (robot frame) is the robot's own
        (a point robot has none), by default robot.sensor_offset_x/y."""
        if sensor_offset is None:
            sensor_offset = (config.robot.sensor_offset_x, config.robot.sensor_offset_y)
        ex = config.explorer
        return cls(config.plate.width, config.plate.height, safety_margin(config), ex.rho,
                   ex.measure_step, float(np.hypot(*np.asarray(sensor_offset, dtype=float))))

    @property
    def min_side(self) -> float:
        """The shortest plate side the envelope allows (module docstring)."""
        return max(2 * max(self.margin, self.rho) + self.step, self.margin + self.offset)

    def check_plate(self) -> None:
        """ConfigError when the plate is too small for the margin and the robot."""
        side = min(self.width, self.height)
        if side < self.min_side:
            why = (f"2 × max(margin {self.margin:.3f}, rho {self.rho:.3f}) + step "
                   f"{self.step:.3f}" if self.min_side > self.margin + self.offset + 1e-12
                   else f"margin {self.margin:.3f} + sensor offset {self.offset:.3f}")
            raise ConfigError(f"plate: a {self.width:g} × {self.height:g} m plate is too small: "
                              f"its shorter side {side:.3f} m is below {self.min_side:.3f} m "
                              f"({why})")

    def edge_distance(self, xy: ArrayLike) -> np.ndarray:
        """Distance of plate-frame points (N, 2) to the nearest edge (negative outside)."""
        plate = Plate.rectangle(self.width, self.height)
        return plate.signed_distance(np.atleast_2d(np.asarray(xy, dtype=float)))

    def check_start(self, x: float, y: float) -> None:
        """ConfigError when the start (plate frame) is within the margin of an edge."""
        d = float(self.edge_distance([x, y])[0])
        if d < self.margin:
            where = "off the plate" if d < 0 else f"{d:.3f} m from the nearest edge"
            raise ConfigError(f"explorer.start_x/start_y: the start ({x:g}, {y:g}) m is {where}; "
                              f"it must be at least the safety margin {self.margin:.3f} m from "
                              f"every edge of the {self.width:g} × {self.height:g} m plate")

    def check_goals(self, goals: ArrayLike, what: str = "goal") -> None:
        """ConfigError naming the first goal (plate frame, (N, 2)) within the margin."""
        g = np.atleast_2d(np.asarray(goals, dtype=float))
        d = self.edge_distance(g)
        bad = np.flatnonzero(~(d >= self.margin))
        if bad.size:
            k = int(bad[0])
            lo, hi = self.margin, (self.width - self.margin, self.height - self.margin)
            raise ConfigError(f"{what} {k + 1} ({g[k, 0]:g}, {g[k, 1]:g}) m is outside the safe "
                              f"area of the {self.width:g} × {self.height:g} m plate (x in "
                              f"[{lo:.3f}, {hi[0]:.3f}], y in [{lo:.3f}, {hi[1]:.3f}] m; "
                              f"{bad.size} of {len(g)} outside)")
