"""Goal selection among the valid frontier points: the strategy contract, the thesis method
and its baselines (thesis sec. 3.1.4–3.1.6).

- ``proposed``: argmax of the utility of eqs. 3.13–3.17 with the estimated plate M̂.
- ``prior``: the same utility with a prior map of the plate in place of M̂ (the thesis'
  upper bound; in simulation the world hands over the true plate).
- ``closest``: the classic frontier method, the closest valid point.
- ``random``: a uniformly random valid point.

A strategy subclasses `Strategy` and registers itself in `STRATEGIES`; its tunables are a
parameter dataclass, read from the ``[strategy.<name>]`` table of the configuration.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from explorer.planning.utility import argmax_random_tie, gain_radius, information_gain, utility
from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.core.geometry import Plate
from ugw_slam.core.registry import Registry
from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PlanningContext:
    """What a strategy may look at when it picks the next goal: beliefs only, no truth."""

    candidates: FloatArray              # (N, 2) valid frontier points, N ≥ 1
    sensor_xy: FloatArray               # (2,) current (estimated) sensor position
    probability: FloatArray             # (ny, nx) grid value, 0.5 = unknown
    spec: GridSpec
    plate_estimate: Plate | None        # M̂, None before the first estimate
    heading: float | None = None        # robot heading estimate [rad] (tracker or backend)
    echoes: FloatArray | None = None    # (T, 3) x, y, first echo of the mapped echoes
    side_votes: FloatArray | None = None   # (4, 2) θ_k and vote share of M̂'s sides

    def distances(self) -> FloatArray:
        """Euclidean distance d(p_k) from the sensor to every candidate."""
        dx, dy = (self.candidates - self.sensor_xy[None, :]).T
        d: FloatArray = np.hypot(dx, dy)
        return d


class Strategy(ABC):
    """Picks the next goal among the valid frontier points.

    `choose` has no side effects (the engine may ask again after setting a goal aside) but
    one: it sets `exhausted` when it judges that no candidate is worth its travel, and the
    planner then ends the run (STOP_LOW_GAIN). `accept` is called once for every plan the
    engine can drive (a safe path exists) and is where a strategy with memory updates it.
    `multi_step` strategies are replanned after every s_exp of travel (sec. 3.1.5), or after
    `replan_step` [m] when they set one.
    """

    name: str = ""
    multi_step: bool = False
    replan_step: float | None = None
    exhausted: bool = False

    @abstractmethod
    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        """Index into ``context.candidates`` of the next goal."""

    def accept(self, context: PlanningContext, index: int) -> None:  # noqa: B027
        """The engine drives to candidate `index` of `context` (no memory by default)."""


#: the strategies a configuration may name (explorer.strategy); filled by `register`
STRATEGIES: Registry[Strategy] = Registry("strategy", "explorer.strategy")


def replan_distance(strategy: Strategy, s_exp: float) -> float:
    """Travel before the next timed replan: the strategy's ``replan_step`` when it set one
    (smaller than s_exp), else s_exp (sec. 3.1.5)."""
    step = strategy.replan_step
    return s_exp if step is None else min(float(step), s_exp)


def utilities(context: PlanningContext, plate: Plate | None, alpha: float) -> FloatArray:
    """U(p_k, M) of every candidate for a given plate M (eqs. 3.13–3.16)."""
    radii = gain_radius(context.candidates, plate)
    gain = information_gain(context.probability, context.spec, context.candidates, radii)
    return utility(context.distances(), gain, alpha)


@STRATEGIES.register("proposed")
class ProposedStrategy(Strategy):
    """The thesis method: argmax of the utility with the estimated plate (eq. 3.17)."""

    name = "proposed"
    multi_step = True

    def __init__(self, alpha: float = 0.7) -> None:
        self.alpha = alpha

    def plate(self, context: PlanningContext) -> Plate | None:
        """The plate M whose nearest-edge distances size the expected view (eq. 3.13)."""
        return context.plate_estimate

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return argmax_random_tie(utilities(context, self.plate(context), self.alpha), rng)


@STRATEGIES.register("prior")
class PriorStrategy(ProposedStrategy):
    """The proposed utility with a prior map of the plate in place of M̂."""

    name = "prior"

    def __init__(self, prior: Plate, alpha: float = 0.7) -> None:
        super().__init__(alpha)
        self.prior = prior

    def plate(self, context: PlanningContext) -> Plate | None:
        return self.prior


@STRATEGIES.register("closest")
class ClosestStrategy(Strategy):
    """Classic frontier exploration: the closest valid frontier point."""

    name = "closest"

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return argmax_random_tie(-context.distances(), rng)


@STRATEGIES.register("random")
class RandomStrategy(Strategy):
    """A valid frontier point drawn uniformly with the run's generator."""

    name = "random"

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        return int(rng.integers(len(context.candidates)))


def make_strategy(name: str, config: Config | None = None, *,
                  prior: Plate | None = None) -> Strategy:
    """Build the strategy registered under `name`: α from explorer.alpha, its tunables from
    the ``[strategy.<name>]`` table, and for ``prior`` the prior map of the plate."""
    config = config if config is not None else Config()
    component = STRATEGIES.get(name)
    alpha = config.explorer.alpha
    if component.factory is PriorStrategy:
        if prior is None:
            raise ConfigError("explorer.strategy: 'prior' needs a prior map of the plate "
                              "(in simulation the world gives the true plate)")
        return PriorStrategy(prior, alpha)
    if component.params is None:
        factory = component.factory
        proposed = isinstance(factory, type) and issubclass(factory, ProposedStrategy)
        return factory(alpha) if proposed else factory()
    return component.factory(config.component("strategy", name), alpha)
