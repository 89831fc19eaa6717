"""PlateMapper: the beamforming map, one grid (ch. 3 occupancy or ch. 4 in-plate points)
and the radius grid behind a single `update()`, and the filtered rectangle estimate.

Per measurement (sensor p, observation with envelope e and first echo d*):
  - beamforming map L += e(r − p·n(θ)) (eq. 3.4);
  - the grid: occupancy ISM (eqs. 3.7-3.9) or in-plate disk + DOA models (ch. 4, using the
    previous estimate M̂_{t−1} for the direction of arrival);
  - radius grid (section 3.1.6).
No grid update when the observation reports no echo (first_echo None). The grids grow
(`GridSpec.grown`) to hold whatever a measurement touches, and the beamforming map to hold
every line within the record's range of the sensor: nothing needs the plate's size.

estimate(): the maximiser of eq. 3.5 over L̂, where every sensor position must lie inside,
and L̂ = F·L with F the support-function mask of the occupancy grid's free cells (eq. 3.11),
or L̂ = Q̂·L with the soft mask of the in-plate grid (eqs. 4.3-4.5).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import Config, MappingConfig
from ugw_slam.core.errors import GeometryError, SignalError
from ugw_slam.core.geometry import as_points
from ugw_slam.core.registry import Registry
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.inplate import InPlateGrid
from ugw_slam.mapping.masks import Q_LEVELS, filtered_map, q_steps, region_support, soft_mask_q
from ugw_slam.mapping.occupancy import OccupancyGrid, union_box
from ugw_slam.mapping.radius import RadiusGrid
from ugw_slam.mapping.rectangle import RectangleEstimate, estimate_rectangle
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

#: room [m] kept between what a measurement touches and the border of the grids
GRID_PAD = 0.1
#: the grids grow by at least this much [m] on a side they must grow on (fewer re-layouts)
GROW_CHUNK = 0.5
#: the largest side [m] the grids may grow to (a 12 × 3 m plate needs about 13 m); a position
#: that would need more is not believable
MAX_GRID_SIDE = 40.0



def first_layout(start: ArrayLike, cell: float) -> GridSpec:
    """The maps' first layout: a square of side 2·GROW_CHUNK around the start; the grids grow
    from it with what the echoes touch, so no plate size is needed."""
    return GridSpec.around(start, GROW_CHUNK, cell)


#: the grids explorer.grid may name; each is built by ``factory(spec, config.mapping)``
GRID_REGISTRY: Registry[OccupancyGrid | InPlateGrid] = Registry("grid", "explorer.grid")


@GRID_REGISTRY.register("occupancy")
def occupancy_grid(spec: GridSpec, m: MappingConfig) -> OccupancyGrid:
    """The occupancy grid of ch. 3 (ISM of eqs. 3.7-3.9)."""
    return OccupancyGrid(spec, beta=m.beta, sigma=m.sigma, clamp=m.logodds_clamp, delta=m.delta)


@GRID_REGISTRY.register("inplate")
def inplate_grid(spec: GridSpec, m: MappingConfig) -> InPlateGrid:
    """The in-plate points grid of ch. 4 (disk and DOA models)."""
    return InPlateGrid(spec, beta=m.beta, sigma=m.sigma, clamp=m.logodds_clamp,
                       threshold=m.inplate_threshold, doa_outside=m.doa_outside,
                       doa_reach=m.doa_reach, gate_margin=m.inplate_gate_margin)


#: the registered grid names (occupancy, inplate)
GRID_KINDS = GRID_REGISTRY.names()


class PlateMapper:
    """All mapping state of one run; see the module docstring."""

    def __init__(self, config: Config, spec: GridSpec, grid: str = "occupancy") -> None:
        if grid not in GRID_REGISTRY:
            raise GeometryError(f"grid kind {grid!r}: expected one of "
                                f"{', '.join(GRID_REGISTRY.names())}")
        m = config.mapping
        self.config = config
        self.spec = spec
        self.grid_kind = grid
        self.beamforming = BeamformingMap.for_grid(
            spec, theta_step=np.deg2rad(m.theta_step_deg), r_step=m.r_step,
            max_range=config.sensing.r_max)
        self.grid: OccupancyGrid | InPlateGrid = GRID_REGISTRY.get(grid).factory(spec, m)
        self.radius_grid = RadiusGrid(spec)
        self.positions: list[FloatArray] = []
        self.observations: list[EchoObservation] = []
        self._sensor_support = np.full(self.beamforming.n_theta, -np.inf)
        self._estimate: RectangleEstimate | None = None
        self._estimate_count = -1
        self._probability: FloatArray | None = None
        self._in_plate: NDArray[np.bool_] | None = None
        # the last `probability` and `in_plate` handed out, with the block of cells the grid
        # has changed since (None: none), for `_refreshed`
        self._kept: dict[str, tuple[NDArray, tuple[int, int, int, int] | None]] = {}

    # -- contract attributes ------------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.positions)

    @property
    def probability(self) -> FloatArray:
        """(ny, nx) grid value: 0 in-plate, 0.5 unknown, 1 outside."""
        if self._probability is None:
            self._probability = self._refreshed("probability", self.grid.probability_in)
        return self._probability

    @property
    def in_plate(self) -> NDArray[np.bool_]:
        """(ny, nx) cells labelled in-plate (below δ, or below 0.3 for the ch. 4 grid).
        Cached until the next update, like `probability`: treat both as read-only."""
        if self._in_plate is None:
            self._in_plate = self._refreshed("in_plate", self.grid.in_plate_in)
        return self._in_plate

    def _refreshed(self, name: str, compute: Callable[[tuple[slice, slice] | None], NDArray]
                   ) -> NDArray:
        """`compute` (a grid's values on a block, or on the whole grid for None) now: the
        values last handed out with the block the grid changed since computed anew (a new
        array: the old one stays as it was), or the whole grid when none are kept."""
        kept = self._kept.get(name)
        if kept is None:
            values = compute(None)
        else:
            values, box = kept
            if box is not None:
                values = values.copy()
                region = (slice(box[0], box[1]), slice(box[2], box[3]))
                values[region] = compute(region)
        self._kept[name] = (values, None)
        return values

    @property
    def radius(self) -> FloatArray:
        """(ny, nx) smallest first echo that covered each cell, +inf where none."""
        return self.radius_grid.values

    # -- input checks -------------------------------------------------------------------
    def _checked_position(self, sensor_xy: ArrayLike) -> FloatArray:
        if np.shape(sensor_xy) != (2,):
            raise GeometryError(f"sensor_xy: expected shape (2,), got {np.shape(sensor_xy)}")
        p = as_points(sensor_xy, "sensor_xy")
        if not self.within_reach(p):
            raise GeometryError(f"sensor_xy ({p[0, 0]:.3f}, {p[0, 1]:.3f}) m: the maps would "
                                f"grow past {MAX_GRID_SIDE:g} m to hold it")
        return p[0]

    def within_reach(self, points: ArrayLike) -> bool:
        """Whether the grids could grow to hold `points` with a record's range around each
        (sides ≤ MAX_GRID_SIDE); False for a NaN or infinite point."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(p)):
            return False
        x0, x1, y0, y1 = self.spec.extent
        reach = self.config.sensing.r_max + GRID_PAD
        lo = np.minimum(p.min(axis=0) - reach, (x0, y0))
        hi = np.maximum(p.max(axis=0) + reach, (x1, y1))
        return bool(np.all(hi - lo <= MAX_GRID_SIDE))

    def _cover(self, p: FloatArray, reach: float) -> None:
        """Grow the grids to hold the disk (p, reach) with GRID_PAD to spare, and the
        beamforming map to hold the lines within its range of p."""
        r = reach + GRID_PAD
        spec = self.spec.grown((p[0] - r, p[1] - r, p[0] + r, p[1] + r), GROW_CHUNK)
        if spec is not None:
            self._kept = {}
            self.grid.regrid(spec)
            self.radius_grid.regrid(spec)
            self.spec = spec
        self.beamforming.cover(p, GROW_CHUNK)

    @staticmethod
    def _checked_observation(obs: EchoObservation) -> float | None:
        for name in ("r_grid", "envelope", "first_echo"):
            if not hasattr(obs, name):
                raise SignalError(f"observation: expected an EchoObservation, "
                                  f"got {type(obs).__name__} without .{name}")
        r, e = np.asarray(obs.r_grid), np.asarray(obs.envelope)
        if r.ndim != 1 or e.shape != r.shape or r.size < 2:
            raise SignalError(f"observation: envelope shape {e.shape} does not match "
                              f"r_grid shape {r.shape} (need matching 1-D, ≥ 2 samples)")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(e))):
            raise SignalError("observation: r_grid or envelope contains NaN or inf")
        if np.any(np.diff(r) <= 0):
            raise SignalError("observation: r_grid must be strictly increasing")
        if obs.first_echo is None:
            return None
        d = float(obs.first_echo)
        if not (np.isfinite(d) and d >= 0.0):
            raise SignalError(f"observation.first_echo must be None or a finite distance ≥ 0 m,"
                              f" got {obs.first_echo}")
        return d

    # -- update ---------------------------------------------------------------------------
    def update(self, sensor_xy: ArrayLike, obs: EchoObservation) -> None:
        """Integrate one measurement into the beamforming map, the grid and the radius grid."""
        p = self._checked_position(sensor_xy)
        d_star = self._checked_observation(obs)
        edges = None
        if d_star is not None and isinstance(self.grid, InPlateGrid):
            prev = self._doa_estimate()
            edges = None if prev is None else (prev.r, prev.theta)
        self._cover(p, 0.0 if d_star is None else self.grid.reach(d_star))
        self.beamforming.add(p, obs.r_grid, obs.envelope)
        if d_star is not None:
            if isinstance(self.grid, InPlateGrid):
                self.grid.update(p, d_star, edges)
            else:
                self.grid.update(p, d_star)
            self.radius_grid.update(p, d_star)
            changed, self.grid.changed = self.grid.changed, None
            self._kept = {name: (values, union_box(box, changed))
                          for name, (values, box) in self._kept.items()}
        np.maximum(self._sensor_support, self.beamforming.normals @ p,
                   out=self._sensor_support)
        self.positions.append(p)
        self.observations.append(obs)
        self._probability = self._in_plate = None

    def _doa_estimate(self) -> RectangleEstimate | None:
        """M̂_{t−1} for the DOA model, recomputed every `mapping.doa_refresh` updates."""
        if self.count == 0:
            return None
        if self.count - self._estimate_count >= self.config.mapping.doa_refresh:
            return self.estimate()
        return self._estimate

    def rebuild(self, sensor_xy: ArrayLike, observations: Sequence[EchoObservation]) -> None:
        """Recompute everything from stored measurements at revised positions (N, 2)."""
        p = as_points(sensor_xy, "sensor_xy")
        if len(p) != len(observations):
            raise GeometryError(f"rebuild: {len(p)} positions but {len(observations)} "
                                "observations")
        for k, obs in enumerate(observations):  # validate all before touching the state
            try:
                self._checked_position(p[k])
                self._checked_observation(obs)
            except (GeometryError, SignalError) as exc:
                raise type(exc)(f"rebuild, measurement {k}: {exc}") from None
        self.beamforming.reset()
        self.grid.reset()
        self.radius_grid.reset()
        self._kept = {}
        self.positions, self.observations = [], []
        self._sensor_support[:] = -np.inf
        self._estimate, self._estimate_count = None, -1
        self._probability = self._in_plate = None
        for pk, obs in zip(p, observations, strict=True):
            self.update(pk, obs)

    # -- estimate -------------------------------------------------------------------------
    def mask(self) -> tuple[FloatArray, NDArray[np.intp] | None]:
        """(lower bound on r per θ row, soft-mask steps or None) defining L̂: F of eq. 3.11
        for the occupancy grid, Q̂ of eqs. 4.3-4.5 for the in-plate grid. Only the block of
        cells ever updated is scanned (the rest is unknown, 0.5)."""
        lower = self._sensor_support.copy()
        block = self.grid.touched
        if block is None:
            steps = np.zeros((len(Q_LEVELS), self.beamforming.n_theta), np.intp)
            return lower, None if isinstance(self.grid, OccupancyGrid) else steps
        sub = self.spec.sub(*block)
        normals = self.beamforming.normals
        if isinstance(self.grid, OccupancyGrid):
            free = region_support(self.grid.below(self.grid.delta, block), sub, normals)
            return np.maximum(lower, free), None
        regions = [self.grid.below(t, block) for t in Q_LEVELS]
        return lower, q_steps(regions, sub, self.beamforming)

    def filtered_map(self) -> NDArray[np.float32]:
        """L̂(r, θ) used by the rectangle estimate (for figures)."""
        lower, steps = self.mask()
        weight = None if steps is None else soft_mask_q(steps, self.beamforming)
        return filtered_map(self.beamforming, lower, weight)

    def estimate(self) -> RectangleEstimate | None:
        """Filtered rectangle estimate M̂ (eq. 3.5); None before the first measurement."""
        if self._estimate_count != self.count:
            lower, weight = self.mask() if self.count else (None, None)
            self._estimate = estimate_rectangle(self.beamforming, lower, weight)
            self._estimate_count = self.count
        return self._estimate
