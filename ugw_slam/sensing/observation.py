"""What the sensing core says about one measurement, and what the mapping layer consumes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class EchoObservation:
    """Correlation z'(r) (eq. 3.1), envelope z(r) (eq. 3.2) and first echo d* on an r grid.

    `first_echo` is the distance [m] to the nearest edge, or None for an explicit "no echo";
    `further_echoes` the detector's next echoes, nearest first (farther edges or ghosts:
    only the pose backend uses them, with backend.further_echoes; the sensing pipeline keeps
    one, `sensing.ECHOES_KEPT`).
    """

    r_grid: NDArray[np.float64]
    correlation: NDArray[np.float64]
    envelope: NDArray[np.float64]
    first_echo: float | None
    further_echoes: tuple[float, ...] = ()

    @property
    def echoes(self) -> tuple[float, ...]:
        """The first echo and the further ones, nearest first; () without a first echo."""
        return () if self.first_echo is None else (self.first_echo, *self.further_echoes)

    @property
    def r_step(self) -> float:
        return float(self.r_grid[1] - self.r_grid[0])
