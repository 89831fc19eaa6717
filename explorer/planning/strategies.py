"""Goal selection among the valid frontier points: the proposed method and its baselines.

A strategy is anything with a ``name``, a ``multi_step`` flag and ``choose(context, rng)``;
register a new one in `STRATEGIES` (or pass an instance to the loop) to try an idea.

- ``proposed``: the utility of eqs. 3.13-3.17 with the estimated plate M̂ (sec. 3.1.4).
- ``prior``: the same utility with the true plate in place of M̂ (the thesis' upper bound).
- ``closest``: the classic frontier method, the closest valid point.
- ``random``: a uniformly random valid point.

``multi_step`` strategies replan after every s_exp of travel (sec. 3.1.5); the others travel
to their goal as in the thesis' comparison, re-checking only its validity on the way. A
multi-step strategy may ask for an earlier replan after a goal it chose by setting a
``replan_step`` attribute [m] (`replan_distance`); None keeps s_exp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from explorer.planning.utility import argmax_random_tie, gain_radius, information_gain, utility
from ugw_slam.core.config import ExplorerConfig
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec


@dataclass(frozen=True)
class PlanningContext:
    """What a strategy may look at when it picks the next goal."""

    candidates: NDArray[np.float64]     # (N, 2) valid frontier points, N ≥ 1
    sensor_xy: NDArray[np.float64]      # (2,) current (estimated) sensor position
    probability: NDArray[np.float64]    # (ny, nx) grid value, 0.5 = unknown
    spec: GridSpec
    plate_estimate: Plate | None        # M̂, None before the first estimate
    plate_true: Plate | None = None     # only simulation knows it (used by "prior")
    heading: float | None = None        # robot heading estimate [rad] (tracker or backend)
    echoes: NDArray[np.float64] | None = None  # (T, 3) x, y, first echo of the mapped echoes

    def distances(self) -> NDArray[np.float64]:
        """Euclidean distance d(p_k) from the sensor to every candidate."""
        return np.hypot(*(self.candidates - self.sensor_xy[None, :]).T)


@runtime_checkable
class Strategy(Protocol):
    name: str
    multi_step: bool

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        """Index into ``context.candidates`` of the next goal."""
        ...


def replan_distance(strategy: object, s_exp: float) -> float:
    """Travel before the next timed replan: the strategy's ``replan_step`` when it set one
    (smaller than s_exp), else s_exp (sec. 3.1.5)."""
    step = getattr(strategy, "replan_step", None)
    return s_exp if step is None else min(float(step), s_exp)


def utilities(context: PlanningContext, plate: Plate | None, alpha: float) -> NDArray:
    """U(p_k, M) of every candidate for a given plate M (eqs. 3.13-3.16)."""
    radii = gain_radius(context.candidates, plate)
    gain = information_gain(context.probability, context.spec, context.candidates, radii)
    return utility(context.distances(), gain, alpha)


@dataclass
class ProposedStrategy:
    """The thesis method: argmax of the utility with the estimated plate (eq. 3.17)."""

    alpha: float = 0.7
    name: str = "proposed"
    multi_step: bool = True

    def plate(self, context: PlanningContext) -> Plate | None:
        """The plate M whose nearest-edge distances size the expected view (eq. 3.13)."""
        return context.plate_estimate

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return argmax_random_tie(utilities(context, self.plate(context), self.alpha), rng)


@dataclass
class PriorStrategy(ProposedStrategy):
    """The proposed utility with the true plate in place of M̂ (simulation only)."""

    name: str = "prior"

    def plate(self, context: PlanningContext) -> Plate | None:
        if context.plate_true is None:
            raise ConfigError("explorer.strategy = 'prior' needs the true plate (simulation)")
        return context.plate_true


@dataclass
class ClosestStrategy:
    """Classic frontier exploration: the closest valid frontier point."""

    name: str = "closest"
    multi_step: bool = False

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return argmax_random_tie(-context.distances(), rng)


@dataclass
class RandomStrategy:
    """A valid frontier point drawn uniformly with the run's generator."""

    name: str = "random"
    multi_step: bool = False

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return int(rng.integers(len(context.candidates)))


#: name -> strategy class; each class is built by `make_strategy` from the explorer section.
STRATEGIES: dict[str, type] = {
    "proposed": ProposedStrategy,
    "closest": ClosestStrategy,
    "random": RandomStrategy,
    "prior": PriorStrategy,
}


def make_strategy(name: str, config: ExplorerConfig | None = None) -> Strategy:
    """Build the strategy registered under `name`; α comes from the explorer config."""
    if name not in STRATEGIES:
        raise ConfigError(f"explorer.strategy: unknown strategy {name!r} "
                          f"(known: {', '.join(STRATEGIES)})")
    cls = STRATEGIES[name]
    config = config if config is not None else ExplorerConfig()
    fields = getattr(cls, "__dataclass_fields__", {})
    return cls(alpha=config.alpha) if "alpha" in fields else cls()

# Strategies beyond the thesis live in their own modules and add themselves to STRATEGIES;
# they import this module, so they are imported last.
import explorer.planning.pathgain  # noqa: E402, F401, I001
