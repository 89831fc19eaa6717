"""Path-gain planner: expected coverage gathered along the way, with a two-goal lookahead.

The thesis utility (eq. 3.16) scores a frontier point by one measurement there; the robot,
however, measures every Δ along its path, and a measurement at q labels about the disk of
radius D(q), D the distance to the nearest edge. This strategy scores a path by the area it
is expected to add to the in-plate region, counted once, per metre (docs/planner.md):

    q_m = s + min(mΔ', L) u,  m = 1 … ⌈L/Δ'⌉                  samples along s → g (length L)
    r_m = max(D_M̂(q_m) − ε, 0)                                expected disk radius from M̂
    A(path) = Σ_c a_c w_c · 1[∃m: |c − q_m| ≤ r_m]            expected new area (union)
    J(g_1, g_2) = A(s → g_1 → g_2) / (L_1 + L_2 + κ(|Δψ_0| + |Δψ_1|) + L_0 + μ D_go)

g_1 ranges over the valid candidates, g_2 over a lattice inside M̂ (or none). Early in the
run M̂'s sides are remembered and unheard sides pushed out, and a sensor midway between two
opposite sides first moves across them (`PathGainStrategy.choose`). The loop still plans
and re-checks every motion, so all safety properties of the candidates are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from explorer.planning.strategies import STRATEGIES, PlanningContext, Strategy, utilities
from explorer.planning.sweep import swept_cells
from explorer.planning.utility import argmax_random_tie
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec, block

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: path × cell values handled at once by `_mean_distance_left`
ROW_BLOCK = 1 << 17


@dataclass(frozen=True)
class GainCells:
    """Pooled unlabelled area inside M̂: block centres (C, 2) and their area a_c w_c (C,)."""

    xy: FloatArray
    area: FloatArray


def gain_cells(probability: FloatArray, spec: GridSpec, plate: Plate, pool: int = 3,
               covered_below: float = 0.2, outside_above: float = 0.8) -> GainCells:
    """Blocks of `pool`×`pool` cells holding the area still to be labelled inside M̂.

    A fine cell counts (w_c = 1) when its value lies in [covered_below, outside_above] and
    its centre lies inside M̂; a block's area is its count times the cell area, its centre
    the centre of the block.
    """
    prob = np.asarray(probability, dtype=float)
    if prob.shape != spec.shape:
        raise GeometryError(f"probability: shape {prob.shape} does not match the grid "
                            f"{spec.shape}")
    if pool < 1:
        raise GeometryError(f"pool: must be >= 1, got {pool}")
    x0, y0, x1, y1 = plate.bounds
    j0 = int(np.floor((x0 - spec.origin[0]) / spec.cell))
    i0 = int(np.floor((y0 - spec.origin[1]) / spec.cell))
    j1 = int(np.ceil((x1 - spec.origin[0]) / spec.cell))
    i1 = int(np.ceil((y1 - spec.origin[1]) / spec.cell))
    if i1 <= i0 or j1 <= j0:
        return GainCells(np.zeros((0, 2)), np.zeros(0))
    # pad the window to whole blocks (padding cells carry no weight)
    hb, wb = -(-(i1 - i0) // pool), -(-(j1 - j0) // pool)
    rows = i0 + np.arange(hb * pool)
    cols = j0 + np.arange(wb * pool)
    xs = spec.origin[0] + (cols + 0.5) * spec.cell
    ys = spec.origin[1] + (rows + 0.5) * spec.cell
    p = block(prob, (i0, i1), (j0, j1), 0.5)                       # beyond the grid: unknown
    weight = np.zeros((hb * pool, wb * pool), dtype=bool)
    weight[:i1 - i0, :j1 - j0] = ((p >= covered_below * (1.0 - 1e-6)) & (p <= outside_above)
                                  & _inside(plate, xs[:j1 - j0], ys[:i1 - i0]))
    counts = weight.reshape(hb, pool, wb, pool).sum(axis=(1, 3)).ravel()
    bx = xs.reshape(wb, pool).mean(axis=1)
    by = ys.reshape(hb, pool).mean(axis=1)
    cx, cy = np.meshgrid(bx, by)
    keep = counts > 0
    xy = np.column_stack([cx.ravel()[keep], cy.ravel()[keep]])
    return GainCells(xy, counts[keep] * spec.cell**2)


def _inside(plate: Plate, xs: FloatArray, ys: FloatArray) -> BoolArray:
    """`plate.contains` at the grid points (xs[j], ys[i]), (Y, X): every edge's signed
    distance r_k − (x cos θ_k + y sin θ_k) ≥ 0, with the products taken once per column
    and row (the same numbers, so the same answer)."""
    r, theta = plate.lines
    c, s = np.cos(theta), np.sin(theta)
    inside = np.ones((len(ys), len(xs)), dtype=bool)
    for k in range(len(r)):
        inside &= r[k] - ((xs * c[k])[None, :] + (ys * s[k])[:, None]) >= 0.0
    return inside


def block_side(plate: Plate, cell: float, pool: int, max_blocks: int) -> int:
    """Cells per side of a gain block: `pool`, or more when M̂'s bounding box would hold
    over `max_blocks` blocks, so that the gain costs about the same on any plate."""
    x0, y0, x1, y1 = plate.bounds
    cells = max(x1 - x0, 0.0) * max(y1 - y0, 0.0) / cell**2
    return max(pool, int(np.ceil(np.sqrt(cells / max(max_blocks, 1)))))


def lookahead_points(plate: Plate, clearance: float, spacing: float) -> FloatArray:
    """Lattice of second goals: points of M̂ at least `clearance` from its edges, on a
    square lattice through the centre of M̂ (so that the mid-lines are on it)."""
    x0, y0, x1, y1 = plate.bounds
    cx, cy = plate.corners.mean(axis=0)
    xs = cx + spacing * np.arange(-np.floor((cx - x0) / spacing), np.floor((x1 - cx) / spacing) + 1)
    ys = cy + spacing * np.arange(-np.floor((cy - y0) / spacing), np.floor((y1 - cy) / spacing) + 1)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    return pts[plate.contains(pts, margin=clearance)]


def _mean_distance_left(cells: GainCells, covered: BoolArray, ends: FloatArray) -> FloatArray:
    """D_go: area-weighted mean distance from each path end to the area it leaves unlabelled
    (the weighted distances a_c·|c − end| taken once per distinct end: many paths end at one
    lattice point; the paths in blocks of rows that stay in the cache)."""
    at, again = np.unique(ends, axis=0, return_inverse=True)
    weighted = cells.area[None, :] * np.hypot(cells.xy[None, :, 0] - at[:, 0, None],
                                              cells.xy[None, :, 1] - at[:, 1, None])
    again = again.ravel()
    out = np.zeros(len(ends))
    rows = max(ROW_BLOCK // max(len(cells.area), 1), 1)
    for s in range(0, len(ends), rows):
        part = covered[s:s + rows]
        total = np.where(part, 0.0, cells.area[None, :]).sum(axis=1)          # (rows,)
        near = np.where(part, 0.0, weighted[again[s:s + rows]]).sum(axis=1)
        out[s:s + rows] = np.where(total > 0, near / np.maximum(total, 1e-12), 0.0)
    return out


def ambiguous_axes(plate: Plate, s: FloatArray, tolerance: float) -> FloatArray:
    """Unit normals (A, 2) of the pairs of opposite sides of M̂ that the sensor sits midway
    between (|d_a − d_b| < tolerance). One echo cannot tell which of the two sent it: the
    side that was never heard only hugs the known region, and the grid is symmetric about
    the sensor, so neither the estimate nor the gain can choose until the sensor moves
    across the pair (then the first echo grows on one side and shrinks on the other)."""
    r, theta = plate.lines
    d = r - (np.cos(theta) * s[0] + np.sin(theta) * s[1])
    n = np.column_stack([np.cos(theta), np.sin(theta)])
    pairs = np.array([[0, 2], [1, 3]])
    ok = np.abs(d[pairs[:, 0]] - d[pairs[:, 1]]) < tolerance
    return n[pairs[ok, 0]]


def side_support(plate: Plate, echoes: FloatArray, tolerance: float,
                 alone: bool = False) -> NDArray[np.int64]:
    """How many mapped echoes each side of M̂ explains: |D_k(q_i) − d_i| < tolerance, with
    D_k(q) = r_k − n_k·q the distance from q to side k (the disk of echo i touches side k).
    With `alone`, only the echoes no other side explains: a side that merely hugs the known
    region touches the disks where the real nearest sides do (a long plate's far end)."""
    e = np.asarray(echoes, dtype=float).reshape(-1, 3)
    r, theta = plate.lines
    dist = r[None, :] - (e[:, :1] * np.cos(theta)[None, :] + e[:, 1:2] * np.sin(theta)[None, :])
    touch = np.abs(dist - e[:, 2:3]) < tolerance
    if alone:
        touch &= touch.sum(axis=1, keepdims=True) == 1
    return np.count_nonzero(touch, axis=0)


def silent_sides(plate: Plate, side_votes: FloatArray, share: float) -> BoolArray:
    """The sides of `plate` (in `plate.lines` order) whose vote share in `side_votes`
    (θ_k, share; matched by angle) is below `share`."""
    _, theta = plate.lines
    v = np.asarray(side_votes, dtype=float).reshape(-1, 2)
    gap = np.abs(np.angle(np.exp(1j * (theta[:, None] - v[None, :, 0]))))
    return v[np.argmin(gap, axis=1), 1] < share


def _with_sides(plate: Plate, r: FloatArray) -> Plate:
    """M̂ with its side offsets replaced by `r` (same angles); M̂ itself when nothing
    moved or the lines bound no rectangle."""
    r_now, theta = plate.lines
    if np.allclose(r, r_now):
        return plate
    try:
        return Plate.from_lines(r, theta)
    except GeometryError:
        return plate


def _angle(u: FloatArray, v: FloatArray) -> FloatArray:
    """Unsigned angle between direction vectors (broadcast); 0 where one is zero."""
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    return np.abs(np.arctan2(cross, dot))


@dataclass(frozen=True)
class PathGainParams:
    """Tunables of the path-gain planner, the ``[strategy.pathgain]`` table (module docstring)."""

    step: float = 0.04                 # Δ' between gain samples along a path [m]
    shrink: float = 0.04               # ε [m]
    pool: int = 3                      # cells per block side for the union test
    max_blocks: int = 2500             # more blocks in M̂'s box → larger blocks (big plates)
    max_samples: int = 50              # gain samples per path at most (longer: wider Δ')
    base_length: float = 0.10          # L_0 [m]
    turn_penalty: float = 0.02         # κ [m/rad]
    hysteresis: float = 0.05           # η
    hysteresis_radius: float = 0.06    # [m]
    top_k: int = 8
    lattice_spacing: float = 0.10      # [m]
    lattice_clearance: float = 0.15    # ρ_2 [m]
    horizon: float = 1.0               # longest second segment [m]
    max_candidates: int = 120          # candidates scored (evenly thinned beyond that)
    cost_to_go: float = 0.6            # μ: weight of D_go in the cost of a path
    memory: float = 0.6                # travel [m] during which M̂'s sides are remembered
    resolve_tolerance: float = 0.04    # [m] sensor "midway" between two opposite sides
    resolve_depth: float = 0.5         # weight of the depth D_M̂(g) while resolving
    resolve_turn: float = 0.1          # [m/rad] keep the heading while resolving
    resolve_limit: float = 0.6         # travel [m] after which ambiguity is no longer resolved
    resolve_square: float = 0.05       # [m] M̂ counts as a square below this side difference
    resolve_span: float = 0.10         # [m] a pair is settled once the sensor moved this across
    opening: float = 0.25              # travel [m] before two pairs are resolved along one axis
    resolve_replan: float = 0.06       # [m] replan this soon after a resolving move
    heard_count: int = 3               # echoes a side of M̂ must explain to count as heard
    heard_tolerance: float = 0.02      # [m] an echo explains a side within this
    optimism: float = 0.4              # [m] unheard sides pushed out for the gain, during memory
    far_optimism: float = 1.0          # [m] silent sides pushed out, after `memory`
    silent_vote: float = 0.25          # a side below this share of the strongest vote is silent
    alone_optimism: float = 0.2        # [m] push, after `memory`, of a side no echo heard alone
    stop_share: float = 0.001          # [1/m] stop when the best J < this share of M̂'s area


@dataclass(frozen=True)
class _Memory:
    """What the planner remembers of the run at one replan (`PathGainStrategy.recall`)."""

    travelled: float                   # sensor travel between the replans so far [m]
    heading: FloatArray | None         # last direction of travel (the placement at first)
    placement: FloatArray | None       # heading the robot was set down with
    seen: FloatArray                   # (T, 2) sensor positions at the replans, this one last
    axes: FloatArray                   # (A, 2) normals of the pairs still to resolve


@STRATEGIES.register("pathgain", params=PathGainParams)
class PathGainStrategy(Strategy):
    """Expected union coverage along a two-goal path per metre (module docstring)."""

    name = "pathgain"
    multi_step = True

    def __init__(self, params: PathGainParams | None = None, alpha: float = 0.7) -> None:
        self.params = params if params is not None else PathGainParams()
        self.alpha = alpha                 # α of the thesis utility in the fallbacks
        self._last_sensor: FloatArray | None = None
        self._last_goal: FloatArray | None = None
        self._heading: FloatArray | None = None
        self._placement: FloatArray | None = None
        self._travelled = 0.0
        self._seen: list[FloatArray] = []
        self._sides: list[tuple[FloatArray, FloatArray]] = []

    def scores(self, context: PlanningContext, heading: FloatArray | None = None) -> FloatArray:
        """J of every candidate (max over its second goals), `heading` the last direction of
        travel; needs context.plate_estimate."""
        p = self.params
        plate = context.plate_estimate
        if plate is None:
            raise GeometryError("pathgain: no plate estimate yet")
        s = np.asarray(context.sensor_xy, dtype=float)
        cand = np.asarray(context.candidates, dtype=float)
        cells = gain_cells(context.probability, context.spec, plate,
                           block_side(plate, context.spec.cell, p.pool, p.max_blocks))
        n = len(cand)
        len1 = np.hypot(*(cand - s).T)
        turn0 = np.zeros(n)
        if heading is not None:
            turn0 = _angle(heading[None, :], cand - s)
        cost1 = len1 + p.turn_penalty * turn0 + p.base_length
        one = np.repeat(s[None, :], n, axis=0)
        first = swept_cells(cells.xy, one, cand, plate, p.step, p.shrink,
                            max_samples=p.max_samples)                      # (N, C)
        gain1 = first.astype(float) @ cells.area
        go1 = (p.cost_to_go * _mean_distance_left(cells, first, cand)
               if p.cost_to_go > 0.0 else 0.0)
        score = gain1 / (cost1 + go1)
        lattice = lookahead_points(plate, p.lattice_clearance, p.lattice_spacing)
        if len(lattice) and p.top_k > 0 and n > 0:
            top = np.argsort(-score, kind="stable")[:p.top_k]
            g1 = cand[top]                                                   # (K, 2)
            seg = lattice[None, :, :] - g1[:, None, :]                       # (K, G, 2)
            len2 = np.hypot(seg[..., 0], seg[..., 1])
            ok = (len2 <= p.horizon) & (len2 > p.step)
            kk, gg = np.nonzero(ok)
            if kk.size:
                starts, ends = g1[kk], lattice[gg]
                turn1 = _angle((g1 - s)[kk], ends - starts)
                both = swept_cells(cells.xy, starts, ends, plate, p.step, p.shrink,
                                   covered=first[top][kk], max_samples=p.max_samples)
                gain2 = both.astype(float) @ cells.area
                cost2 = (cost1[top][kk] + len2[kk, gg] + p.turn_penalty * turn1)
                if p.cost_to_go > 0.0:
                    cost2 = cost2 + p.cost_to_go * _mean_distance_left(cells, both, ends)
                best = np.full(len(top), -np.inf)
                np.maximum.at(best, kk, gain2 / cost2)
                score[top] = np.maximum(score[top], best)
        if self._last_goal is not None:
            near = np.hypot(*(cand - self._last_goal).T) <= p.hysteresis_radius
            score = np.where(near, score * (1.0 + p.hysteresis), score)
        return score

    def remembered(self, plate: Plate, memory: _Memory) -> Plate:
        """M̂ for the gain: during the first `memory` of travel, every side pushed out to the
        farthest position a parallel side (within 3°) had in the estimates of the earlier
        gain replans and this one (those of the resolving moves are not stored)."""
        if memory.travelled >= self.params.memory:
            return plate
        r, theta = plate.lines
        out = r.copy()
        for r_old, t_old in [*self._sides, (r, theta)]:
            gap = np.abs(np.angle(np.exp(1j * (theta[:, None] - t_old[None, :]))))
            far = np.where(gap < np.deg2rad(3.0), r_old[None, :], -np.inf).max(axis=1)
            out = np.maximum(out, far)
        return _with_sides(plate, out)

    def optimistic(self, plate: Plate, echoes: FloatArray | None, memory: _Memory,
                   side_votes: FloatArray | None = None) -> Plate:
        """M̂ for the gain: during the first `memory` of travel, every side that fewer than
        `heard_count` mapped echoes explain (`side_support`) pushed out by `optimism`. An
        unheard side only hugs the known region (the estimate has nothing beyond it), so
        the plate may well go on there; a side that many echoes touch is where it ends.
        Later, every side whose beamforming vote is below `silent_vote` of the strongest
        side's (`silent_sides`: no edge within the record's range, the far end of a long
        plate) is pushed out by `far_optimism`, and every side that fewer than `heard_count`
        echoes explain alone (a mirror of the edge the sensor runs along, which every disk
        touches with it) by `alone_optimism`."""
        p = self.params
        if memory.travelled >= p.memory:
            push = np.zeros(4)
            if side_votes is not None and p.far_optimism > 0.0:
                push = p.far_optimism * silent_sides(plate, side_votes, p.silent_vote)
            if echoes is not None and p.alone_optimism > 0.0:
                alone = side_support(plate, echoes, p.heard_tolerance, alone=True)
                push = np.maximum(push, p.alone_optimism * (alone < p.heard_count))
            return _with_sides(plate, plate.lines[0] + push)
        if echoes is None or p.optimism <= 0.0:
            return plate
        unheard = side_support(plate, echoes, p.heard_tolerance) < p.heard_count
        return _with_sides(plate, plate.lines[0] + p.optimism * unheard)

    def ambiguous(self, plate: Plate, s: FloatArray, travelled: float,
                  seen: FloatArray) -> FloatArray:
        """Normals (A, 2) of the pairs still to resolve: `ambiguous_axes`, during the first
        `resolve_limit` of travel; unless M̂ is a square, only the pairs across which the
        sensor (at its replans, `seen`) has moved less than `resolve_span`."""
        p = self.params
        if travelled >= p.resolve_limit:
            return np.zeros((0, 2))
        axes = ambiguous_axes(plate, s, p.resolve_tolerance)
        r, _ = plate.lines
        if len(axes) and abs((r[0] + r[2]) - (r[1] + r[3])) >= p.resolve_square:
            proj = seen @ axes.T                                             # (T, A)
            axes = axes[np.ptp(proj, axis=0) < p.resolve_span]
        return axes

    def across(self, moves: FloatArray, axes: FloatArray, travelled: float) -> FloatArray:
        """How far each move (N, 2) goes across the ambiguous pairs (A, 2): across every
        pair at once (min) during the `opening` or for one pair; later, with two pairs,
        along one axis (max − min)."""
        proj = np.abs(moves @ axes.T)                                        # (N, A)
        if len(axes) > 1 and travelled >= self.params.opening:
            return proj.max(axis=1) - proj.min(axis=1)
        return proj.min(axis=1)

    def recall(self, context: PlanningContext) -> _Memory:
        """The run as remembered at this replan, without changing the memory: travel and
        heading up to the sensor now, the placement heading at the first plan."""
        s = np.asarray(context.sensor_xy, dtype=float)
        placement, heading = self._placement, self._heading
        if placement is None and context.heading is not None:
            placement = np.array([np.cos(context.heading), np.sin(context.heading)])
            heading = placement
        travelled = self._travelled
        if self._last_sensor is not None:
            move = s - self._last_sensor
            travelled += float(np.hypot(*move))
            if np.hypot(*move) > 1e-3:
                heading = move
        seen = np.array([*self._seen, s])
        plate = context.plate_estimate
        axes = np.zeros((0, 2)) if plate is None else self.ambiguous(plate, s, travelled, seen)
        return _Memory(travelled, heading, placement, seen, axes)

    def choose(self, context: PlanningContext, rng: np.random.Generator) -> int:
        """Index of the next goal: thesis utility without M̂ before the first estimate, the
        resolving move while the sensor is midway between opposite sides, else argmax J
        (the thesis utility with M̂ when no path is expected to gain anything)."""
        self.exhausted = False
        memory = self.recall(context)
        s = np.asarray(context.sensor_xy, dtype=float)
        plate = context.plate_estimate
        if plate is None:
            return argmax_random_tie(utilities(context, None, self.alpha), rng)
        if len(memory.axes):
            across = self.across(np.asarray(context.candidates, dtype=float) - s, memory.axes,
                                 memory.travelled)
            depth = plate.signed_distance(context.candidates)
            turn = (np.zeros(len(depth)) if memory.placement is None
                    else _angle(memory.placement[None, :], context.candidates - s))
            return argmax_random_tie(across + self.params.resolve_depth * depth
                                     - self.params.resolve_turn * turn, rng)
        cand = context.candidates
        idx = np.arange(len(cand))
        if len(cand) > self.params.max_candidates:
            idx = np.linspace(0, len(cand) - 1, self.params.max_candidates).round().astype(int)
            idx = np.unique(idx)
        gain_plate = self.optimistic(self.remembered(plate, memory), context.echoes, memory,
                                     context.side_votes)
        sub = PlanningContext(cand[idx], s, context.probability, context.spec, gain_plate)
        score = self.scores(sub, memory.heading)
        # the stopping rule: the best route labels less than stop_share of M̂ per metre
        p = self.params
        self.exhausted = bool(p.stop_share > 0.0 and memory.travelled >= p.memory
                              and score.max(initial=0.0) < p.stop_share * plate.area)
        if not np.any(score > 0):
            return argmax_random_tie(utilities(context, context.plate_estimate, self.alpha), rng)
        return int(idx[argmax_random_tie(score, rng)])

    def accept(self, context: PlanningContext, index: int) -> None:
        """Remember this replan: travel, heading, sensor position, M̂'s sides (gain replans
        during `memory`), the goal (for the hysteresis) and an early replan after a one-axis
        resolving move (`replan_step`: a few echoes settle the pair)."""
        memory = self.recall(context)
        s = np.asarray(context.sensor_xy, dtype=float)
        self._placement, self._heading = memory.placement, memory.heading
        self._travelled = memory.travelled
        self._last_sensor = s.copy()
        self._seen.append(s.copy())
        plate = context.plate_estimate
        if plate is not None and not len(memory.axes) and memory.travelled < self.params.memory:
            r, theta = plate.lines
            self._sides.append((r.copy(), theta.copy()))
        self.replan_step = (self.params.resolve_replan
                            if len(memory.axes) and memory.travelled >= self.params.opening
                            else None)
        self._last_goal = np.asarray(context.candidates[index], dtype=float).copy()
