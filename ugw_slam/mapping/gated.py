"""The plate maps behind the echo gate: plate mapper + clearance bound, with a replayable log.

Every first echo is offered to the echo gate of the clearance bound (`ClearanceGrid.offer`:
the edge distance is 1-Lipschitz, e(s) ≤ d*_k + |s − s_k|) before the plate mapper
(occupancy or in-plate grid, radius grid, beamforming rectangle) sees it; a dropped or
disputed echo reaches the mapper as "no echo". The start measurements are held back and
offered in `start_order`. The gate's decisions are logged in the order taken, so that
`rebuild` can redo both maps at revised sensor positions (a pose backend's smoothed
trajectory) with the decisions as they were taken; an echo the gate later retracted, or
whose vote it took, leaves the mapper too. While the propagation model is not yet confident,
the bound's disks take each echo times `bound_scale` < 1 (the waves may be slower than the
model; the gate judges the echoes as heard), except the start measurements: the robot is set
down at least the safety margin from the edges, and they only have to let it move
(docs/decisions.md, "online propagation"); `reheard` redoes both maps, gate included, from
the records sensed with a new model. With a pose backend that estimates the echoes' distance
scale κ, both maps take every echo distance (and the record's range grid) times
`distance_scale` = κ̂; `received` keeps them as the sensor gave them.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import Config
from ugw_slam.mapping.clearance import ClearanceGrid, Verdict, start_order
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]


class GateDecision(NamedTuple):
    """One logged decision: echo `index` (mapper order) folded into the bound as heard
    (`echo`, `short`: disputed as too short; its disk times `scale`), or (index, None,
    False): its vote taken."""

    index: int
    echo: float | None
    short: bool
    scale: float = 1.0


class GatedMaps:
    """Mapper and clearance bound fed through the echo gate (module docstring)."""

    def __init__(self, config: Config, spec: GridSpec, grid: str | None = None) -> None:
        self.config = config
        self.grid = grid if grid is not None else config.explorer.grid
        self.mapper = PlateMapper(config, spec, grid=self.grid)
        self.clearance = ClearanceGrid(spec, tolerance=config.explorer.echo_tolerance)
        self.log: list[GateDecision] = []
        self.pose_index: list[int] = []          # backend pose of each mapper observation
        self.gated: list[EchoObservation] = []   # each mapper observation as the gate passed it
        self.received: list[EchoObservation] = []   # … and as the sensor gave it
        self.rejected = 0                        # echoes dropped plus disks retracted
        self.stale = False                       # the gate took back an echo the maps hold
        self.version = 0                         # counts changes of the maps
        self.bound_scale = 1.0                   # echo distance factor of the clearance bound
        self.distance_scale = 1.0                # echo distance factor of both maps (κ̂)
        self.start_count = 0                     # measurements of the first hold
        self._held: list[tuple[FloatArray, EchoObservation, int]] | None = None

    @property
    def spec(self) -> GridSpec:
        """The grids' layout now (it grows with the mapped area)."""
        return self.mapper.spec

    # -- feeding ------------------------------------------------------------------------
    @property
    def holding(self) -> bool:
        """Measurements are held back (between `hold` and `release`)."""
        return self._held is not None

    def hold(self) -> None:
        """Hold the next measurements back until `release` (the start measurements)."""
        self._held = []

    def add(self, sensor_xy: ArrayLike, obs: EchoObservation,
            pose_index: int = -1) -> Verdict | None:
        """Offer one measurement taken at backend pose `pose_index` to the gate and map it as
        judged; returns the verdict (None while held)."""
        xy = np.asarray(sensor_xy, dtype=float)
        if self._held is not None:
            self._held.append((xy.copy(), obs, pose_index))
            return None
        scaled = scaled_observation(obs, self.distance_scale)
        verdict = self._offer(xy, scaled, self.mapper.count, self.bound_scale)
        self._map(xy, obs, scaled, verdict, pose_index)
        return verdict

    def release(self) -> list[Verdict]:
        """Map the held measurements: the gate hears them in `start_order` (a too-short or
        too-long first echo would otherwise be the only voter on the next ones), the mapper
        gets them in the order taken. Returns their verdicts in that order."""
        held, self._held = self._held or [], None
        if self.mapper.count == 0:
            self.start_count = len(held)
        scaled = [scaled_observation(obs, self.distance_scale) for _, obs, _ in held]
        order = start_order([obs.first_echo for obs in scaled])
        first = self.mapper.count
        scale = 1.0 if first == 0 else self.bound_scale
        verdicts = {k: self._offer(held[k][0], scaled[k], first + k, scale) for k in order}
        for k, (xy, obs, pose_k) in enumerate(held):
            self._map(xy, obs, scaled[k], verdicts[k], pose_k)
        return [verdicts[k] for k in range(len(held))]

    def _offer(self, xy: FloatArray, obs: EchoObservation, index: int,
               scale: float) -> Verdict:
        """The echo gate on the first echo of the measurement that will be the mapper's
        `index`-th, its disk times `scale`; its decision and any vote it took are logged."""
        echo = obs.first_echo
        unvoted = len(self.clearance.unvoted_tags)
        verdict = self.clearance.offer(xy, echo, self.config.explorer.echo_gate, tag=index,
                                       scale=scale)
        if echo is not None and not verdict.dropped:
            self.log.append(GateDecision(index, float(echo), verdict.mapped is None, scale))
        for k in self.clearance.unvoted_tags[unvoted:]:
            self.log.append(GateDecision(k, None, False))
            self.stale = True
        return verdict

    def _map(self, xy: FloatArray, received: EchoObservation, obs: EchoObservation,
             verdict: Verdict, pose_index: int) -> None:
        """The mapper sees `obs` (`received` times the distance scale), with "no echo" for a
        first echo dropped or disputed."""
        self.received.append(received)
        obs = _as_gated(obs, verdict)
        self.mapper.update(xy, obs)
        self.clearance.spec = self.mapper.spec   # the layout its mask fills, maybe grown
        self.pose_index.append(pose_index)
        self.gated.append(obs)
        self.stale = self.stale or verdict.retracted > 0
        self.rejected += verdict.dropped + verdict.retracted
        self.version += 1

    # -- rebuilding ---------------------------------------------------------------------
    def rebuild(self, positions: ArrayLike) -> bool:
        """Both maps anew from the stored measurements at `positions` (one per mapper
        observation), replaying the logged gate decisions rather than the gate; the mapper
        gets every echo the replay neither retracted nor took the vote of. False (maps
        kept) when the grids could not grow to hold a position (`PlateMapper.within_reach`):
        better the old maps than measurements lost."""
        at = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(at) == 0 or len(at) != len(self.gated) or not self.mapper.within_reach(at):
            return False
        self.clearance = ClearanceGrid(self.spec, tolerance=self.config.explorer.echo_tolerance)
        for k, echo, short, scale in self.log:
            if k >= len(at):   # judged, but not mapped yet when the run was interrupted
                continue
            if echo is None:
                self.clearance.unvote(k)
            else:
                self.clearance.update(at[k], echo, short=short, tag=k, scale=scale)
        self._rebuild_mapper(at)
        return True

    def _rebuild_mapper(self, at: FloatArray) -> None:
        """The mapper anew at `at` from the echoes the rebuilt bound kept; a new version."""
        self.mapper.rebuild(at, self._kept_echoes())
        self.clearance.spec = self.mapper.spec
        self.stale = False
        self.version += 1

    def _kept_echoes(self) -> list[EchoObservation]:
        """The gated observations, less the echoes the bound retracted or took the vote of."""
        out = {*self.clearance.retracted_tags, *self.clearance.unvoted_tags}
        return [dataclasses.replace(obs, first_echo=None)
                if k in out and obs.first_echo is not None else obs
                for k, obs in enumerate(self.gated)]

    def reheard(self, observations: list[EchoObservation], bound_scale: float = 1.0,
                distance_scale: float | None = None, positions: ArrayLike | None = None
                ) -> bool:
        """Both maps anew from `observations` (the mapped records, sensed again or as
        received, mapper order) times `distance_scale` (default: kept) at `positions`
        (default: the mapper's), through the gate with the bound taking echoes times
        `bound_scale`: the start measurements in `start_order`, then the rest as taken. False
        (maps kept) when the grids could not grow to hold a position."""
        at = np.array(self.mapper.positions if positions is None else positions,
                      dtype=float).reshape(-1, 2)
        if len(observations) != len(at) or len(at) != len(self.mapper.positions):
            raise ValueError(f"reheard: {len(observations)} observations and {len(at)} "
                             f"positions for {len(self.mapper.positions)} mapped measurements")
        if not self.mapper.within_reach(at):
            return False
        self.bound_scale = float(bound_scale)
        if distance_scale is not None:
            self.distance_scale = float(distance_scale)
        self.received = list(observations)
        observations = [scaled_observation(o, self.distance_scale) for o in observations]
        self.clearance = ClearanceGrid(self.spec, tolerance=self.config.explorer.echo_tolerance)
        self.log, self.rejected = [], 0
        n0 = min(self.start_count, len(at))
        scales = [1.0 if k < n0 else self.bound_scale for k in range(len(at))]
        verdicts: dict[int, Verdict] = {}
        for k in [*start_order([o.first_echo for o in observations[:n0]]),
                  *range(n0, len(at))]:
            verdicts[k] = self._offer(at[k], observations[k], k, scales[k])
            self.rejected += verdicts[k].dropped + verdicts[k].retracted
        self.gated = [_as_gated(obs, verdicts[k]) for k, obs in enumerate(observations)]
        self._rebuild_mapper(at)
        return True

    def bound_scale_at(self, point: ArrayLike) -> float:
        """The bound's echo scale that holds at `point`: 1 within the start measurements'
        disks (they enter it unscaled), else `bound_scale`."""
        p = np.asarray(point, dtype=float).reshape(2)
        for k in range(min(self.start_count, len(self.received))):
            echo = self.received[k].first_echo
            if echo is not None and (np.hypot(*(p - self.mapper.positions[k]))
                                     <= echo * self.distance_scale):
                return 1.0
        return self.bound_scale

    def unknown(self, threshold: float) -> NDArray[np.bool_]:
        """Cells neither labelled in-plate nor known to be outside."""
        return ~self.mapper.in_plate & (self.mapper.probability <= threshold)


def scaled_observation(obs: EchoObservation, scale: float) -> EchoObservation:
    """`obs` with its echo distances and range grid times `scale` (the same record heard
    with waves `scale` times faster than the model)."""
    if scale == 1.0:
        return obs
    first = None if obs.first_echo is None else obs.first_echo * scale
    return dataclasses.replace(obs, r_grid=obs.r_grid * scale, first_echo=first,
                               further_echoes=tuple(d * scale for d in obs.further_echoes))


def _as_gated(obs: EchoObservation, verdict: Verdict) -> EchoObservation:
    """`obs` as the mapper gets it: "no echo" when the gate dropped or disputed the first
    echo."""
    if verdict.mapped != obs.first_echo:
        obs = dataclasses.replace(obs, first_echo=verdict.mapped)
    return obs
