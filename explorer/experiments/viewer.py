"""The live viewer of a run: a loop observer that logs the `LoopState` to Rerun.

`RunViewer` streams to a spawned Rerun viewer (`--view`), to an .rrd recording (`--save-view
FILE`, opened later with `rerun FILE`) or both. Every measurement adds a row of the newest
segment of the believed and the true sensor path, the sensor with its heading and echo
circles, the record's correlation z'(r) and envelope z(r) with its echoes, and the scalars
(coverage, in-plate area, first echo, position error, plans so far); these rows are sent
as columns at most every SEND_EVERY seconds. The grid is logged on the first measurement,
after every new plan and at least every `grid_every` measurements; frontiers, goal,
planned path and the plate estimate when they change. Entity paths, timelines and the
measured cost are in docs/viewer.md. The viewer never stops the run: the first failure of
Rerun is reported once on stderr and the viewer switches itself off. Needs the `viz` extra
(rerun-sdk); nothing here imports it before a `RunViewer` is made.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from explorer.engine.explorer import LoopState
    from explorer.planning.frontiers import Frontiers
    from ugw_slam.core.geometry import Plate
    from ugw_slam.mapping.grid import GridSpec

FloatArray = NDArray[np.float64]

#: how to install the viewer
INSTALL_HINT = 'pip install -e ".[viz]"'
#: the grid is logged at least every this many measurements (and after every new plan)
GRID_EVERY = 20
#: the per-measurement rows are sent at most this often [s], and at the end of the run
SEND_EVERY = 0.1
#: timelines: the measurement index, and the distance travelled in millimetres
MEASUREMENT, DISTANCE = "measurement", "distance_mm"
#: echo view: the height [m of the view] of the record's largest envelope value (the view
#: shows r ∈ [0, 2] m at equal scale), and the spacing [m] of the r axis ticks
ECHO_HEIGHT, TICK = 0.6, 0.5
#: the draw order of the plate estimate: above the true plate (lines draw at 20)
ESTIMATE_ON_TOP = 25.0
#: the length [m] of the heading arrow
HEADING = 0.08
#: the scalars under metrics/ (one plot each)
METRICS = ("coverage", "in_plate_area_m2", "first_echo_m", "position_error_m", "replans")
#: grid grey levels: in-plate (probability 0) to outside (probability 1)
GREY_IN, GREY_OUT = 240, 25
#: the colours (RGB) of what is drawn
COLORS = {
    "plate_true": (0, 170, 0), "plate_estimate": (230, 40, 40),
    "believed": (255, 150, 0), "true": (40, 110, 255), "valid": (230, 0, 0),
    "invalid": (150, 60, 200), "goal": (255, 215, 0), "echo": (0, 200, 220),
    "further": (0, 110, 120), "correlation": (150, 150, 150), "envelope": (40, 110, 255),
    "axis": (200, 200, 200),
}


def rerun_missing() -> str | None:
    """None when Rerun can be imported, else the one-line reason with the fix."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return f"the viewer needs Rerun (rerun-sdk), which is not installed: {INSTALL_HINT}"
    return None


def grid_image(probability: FloatArray) -> NDArray[np.uint8]:
    """The grid as grey levels, row i at image row i: in-plate light, unknown mid grey,
    outside dark (the colours of Fig. 3.10 on the viewer's dark background)."""
    p = np.clip(np.nan_to_num(probability, nan=0.5), 0.0, 1.0)
    return (GREY_OUT + (1.0 - p) * (GREY_IN - GREY_OUT)).astype(np.uint8)


def frontier_valid(fr: Frontiers, aside: NDArray[np.bool_] | None,
                   spec: GridSpec) -> NDArray[np.bool_]:
    """The frontiers' valid flags, a cell `aside` (set aside by the planner) not valid, as
    in the figures, when the frontiers lie on the grid `spec` (it may have grown since the
    plan that found them)."""
    if aside is None or aside.shape != spec.shape or not len(fr):
        return fr.valid
    ny, nx = spec.shape
    if fr.rows.max() >= ny or fr.cols.max() >= nx or not np.allclose(
            fr.xy, np.column_stack([spec.origin[0] + (fr.cols + 0.5) * spec.cell,
                                    spec.origin[1] + (fr.rows + 0.5) * spec.cell])):
        return fr.valid
    return fr.valid & ~aside[fr.rows, fr.cols]


def _ring(plate: Plate) -> FloatArray:
    return np.vstack([plate.corners, plate.corners[:1]])


def blueprint() -> Any:
    """The layout: the plate view left; the echo view and the scalar plots right. Both
    spatial views hang from "/" so that the y flip of `world` and `echo` applies; the
    paths keep their history (a visible time range from the start)."""
    import rerun.blueprint as rrb

    history = rrb.VisibleTimeRanges([
        rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative())
        for t in (MEASUREMENT, DISTANCE)])
    plate = rrb.Spatial2DView(name="plate", origin="/", contents="/world/**",
                              overrides={"/world/path": history})
    plots = rrb.Tabs(*(rrb.TimeSeriesView(name=name, origin=f"/metrics/{name}")
                       for name in METRICS))
    echo = rrb.Spatial2DView(name="echo: z'(r) grey, z(r) blue, echoes; r [m]", origin="/",
                             contents="/echo/**")
    return rrb.Blueprint(rrb.Horizontal(plate, rrb.Vertical(echo, plots), column_shares=[3, 2]),
                         rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=DISTANCE, state="collapsed",
                                       play_state="following"))


class _Rows:
    """The rows of one per-measurement entity not sent yet: for each of its archetypes the
    values of its fields, instance by instance, and each row's number of instances."""

    def __init__(self, *parts: tuple[Any, tuple[str, ...]]) -> None:
        self.parts = parts
        self.clear()

    def clear(self) -> None:
        self.steps: list[int] = []
        self.mm: list[int] = []
        self.values: list[list[list[Any]]] = [[[] for _ in names] for _, names in self.parts]
        self.lengths: list[list[int]] = [[] for _ in self.parts]

    def add(self, step: int, mm: int, *fields: tuple[Any, ...]) -> None:
        """One row: for each archetype, its fields' values (as many as it has instances)."""
        self.steps.append(step)
        self.mm.append(mm)
        for values, lengths, row in zip(self.values, self.lengths, fields, strict=True):
            lengths.append(len(row[0]))
            for column, items in zip(values, row, strict=True):
                column.extend(items)

    def send(self, rr: Any, rec: Any, entity: str) -> None:
        """The rows as columns, in one call; then none is left."""
        if not self.steps:
            return
        columns: list[Any] = []
        for (archetype, names), values, lengths in zip(self.parts, self.values, self.lengths,
                                                      strict=True):
            fields = {name: _packed(v) for name, v in zip(names, values, strict=True)}
            columns += archetype.columns(**fields).partition(lengths)
        rec.send_columns(entity, indexes=[rr.TimeColumn(MEASUREMENT, sequence=self.steps),
                                          rr.TimeColumn(DISTANCE, sequence=self.mm)],
                         columns=columns)
        self.clear()


class RunViewer:
    """A loop observer logging each `LoopState` to Rerun (module docstring); `close` it
    after the run. `save` is the .rrd file to write; `spawn` starts (or reaches) a viewer
    on this machine. The per-measurement rows are sent as columns, one call per entity, at
    most every SEND_EVERY seconds (the recording holds the same rows either way). Raises
    RuntimeError when the file cannot be created."""

    def __init__(self, application: str, *, spawn: bool = False, save: Path | None = None,
                 grid_every: int = GRID_EVERY) -> None:
        import rerun as rr

        self.rr, self.grid_every = rr, grid_every
        self.rec = rr.RecordingStream(f"ugw_{application}")
        sinks: list[Any] = []
        if spawn:
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        if save is not None:
            sinks.append(rr.FileSink(str(save)))
        self.rec.set_sinks(*sinks, default_blueprint=blueprint())
        self.failed = False
        self._grid_at = self._replans = -1
        self._seen: dict[str, object] = {}   # the plan's objects logged last
        self._axis_logged = False
        self._sent = time.monotonic()
        strips, points = (rr.LineStrips2D, ("strips",)), (rr.Points2D, ("positions",))
        self._rows = {
            "world/path": _Rows(strips),
            "world/sensor": _Rows(points, (rr.Arrows2D, ("origins", "vectors"))),
            "world/echo": _Rows((rr.Ellipses2D, ("centers", "half_sizes"))),
            "echo/signal": _Rows(strips),
            "echo/echoes": _Rows(strips, (rr.Points2D, ("positions", "labels"))),
            **{f"metrics/{m}": _Rows((rr.Scalars, ("scalars",))) for m in METRICS},
        }
        self._static()

    # -- the observer -----------------------------------------------------------------
    def __call__(self, state: LoopState) -> None:
        if self.failed:
            return
        try:
            self._log(state)
            if time.monotonic() - self._sent >= SEND_EVERY:
                self._send()
        except Exception as exc:  # noqa: BLE001 - the viewer must never stop the run
            self._fail(exc)

    def close(self, final: LoopState | None = None) -> None:
        """Log `final`, the state after the run (its grid and frontiers, no goal), at the
        last measurement; then send what is left and close the sinks (the .rrd is complete
        after this)."""
        if self.failed:
            return
        try:
            self._send()
            if final is not None and final.step > 0:
                self._at(final)
                self._log_grid(final)
                self._log_plan(final, np.asarray(final.believed[-1], dtype=float))
                for entity in ("world/goal", "world/plan"):   # none is pursued any more
                    self.rec.log(entity, self.rr.Clear(recursive=False))
            self.rec.flush(timeout_sec=5.0)
            self.rec.disconnect()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _fail(self, exc: Exception) -> None:
        """Switch the viewer off, saying why on one line (above a progress bar)."""
        from tqdm import tqdm

        self.failed = True
        tqdm.write(f"ugw: viewer: {' '.join(str(exc).split()) or type(exc).__name__}; "
                   "the run goes on without it", file=sys.stderr)

    def _send(self) -> None:
        for entity, rows in self._rows.items():
            rows.send(self.rr, self.rec, entity)
        self._sent = time.monotonic()

    def _at(self, state: LoopState) -> None:
        """The time of `state` for the logs that follow."""
        self.rec.set_time(MEASUREMENT, sequence=state.step)
        self.rec.set_time(DISTANCE, sequence=_mm(state))

    # -- what is logged ---------------------------------------------------------------
    def _static(self) -> None:
        """The y flip of the spatial roots, and every entity's colours, sizes and series
        names (static: logged once, not with every row)."""
        rr, c = self.rr, COLORS
        ui = rr.components.Radius.ui_points
        for root in ("world", "echo"):   # y up, as in the figures
            self.rec.log(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        styles = {
            "world/path": rr.LineStrips2D.from_fields(colors=[c["believed"], c["true"]],
                                                      radii=[ui(2.5), ui(1.2)]),
            "world/sensor": [rr.Points2D.from_fields(colors=[c["believed"], c["true"]],
                                                     radii=[ui(5.0), ui(3.5)]),
                             rr.Arrows2D.from_fields(colors=c["believed"], radii=ui(1.5))],
            "world/echo": rr.Ellipses2D.from_fields(colors=[c["echo"], c["further"]],
                                                    line_radii=ui(1.0)),
            "world/plate/true": rr.LineStrips2D.from_fields(colors=c["plate_true"],
                                                            radii=ui(3.0)),
            "world/plate/estimate": rr.LineStrips2D.from_fields(
                colors=c["plate_estimate"], radii=ui(1.5), draw_order=ESTIMATE_ON_TOP),
            "world/frontiers": rr.Points2D.from_fields(radii=ui(2.0)),
            "world/goal": rr.Points2D.from_fields(colors=c["goal"], radii=ui(5.0),
                                                  labels=["goal"]),
            "world/plan": rr.LineStrips2D.from_fields(colors=c["goal"], radii=ui(1.0)),
            "echo/signal": rr.LineStrips2D.from_fields(
                colors=[c["correlation"], c["envelope"]], radii=ui(1.0)),
            "echo/echoes": [rr.LineStrips2D.from_fields(colors=[c["echo"], c["further"]],
                                                        radii=ui(1.5)),
                            rr.Points2D.from_fields(colors=[c["echo"], c["further"]],
                                                    radii=0.0)],
        }
        for name in METRICS:
            styles[f"metrics/{name}"] = rr.SeriesLines(names=name)
        for path, style in styles.items():
            self.rec.log(path, *(style if isinstance(style, list) else [style]), static=True)

    def _log(self, state: LoopState) -> None:
        rows, step, mm = self._rows, state.step, _mm(state)
        paths = [state.believed[-2:]]
        if state.trajectory is not state.believed:   # the simulated world's truth
            paths.append(state.trajectory[-2:])
        path = np.array(paths, dtype=float)   # (paths, points, 2)
        xy = path[0, -1]
        if len(path) > 1:
            rows["metrics/position_error_m"].add(step, mm, ([np.hypot(*(path[1, -1] - xy))],))
        rows["world/path"].add(step, mm, (list(path),))
        heading = HEADING * np.array([np.cos(state.heading), np.sin(state.heading)])
        rows["world/sensor"].add(step, mm, (path[:, -1],), ([xy], [heading]))
        self._log_echo(state, xy)
        if state.coverage is not None:
            rows["metrics/coverage"].add(step, mm, ([state.coverage],))
        else:
            area = float(np.count_nonzero(state.mapper.in_plate)) * state.spec.cell**2
            rows["metrics/in_plate_area_m2"].add(step, mm, ([area],))
        if state.replans != self._replans:
            rows["metrics/replans"].add(step, mm, ([float(state.replans)],))
            self._at(state)
            self._log_grid(state)
        elif state.step - self._grid_at >= self.grid_every:
            self._at(state)
            self._log_grid(state)
        self._log_plan(state, xy)

    def _log_grid(self, state: LoopState) -> None:
        """The grid as an image placed on its cells (it may have grown since the last)."""
        rr, spec = self.rr, state.spec
        self.rec.log("world/grid", rr.Transform3D(translation=[spec.origin[0], spec.origin[1], 0.0],
                                                  scale=[spec.cell, spec.cell, 1.0]),
                     rr.Image(grid_image(state.mapper.probability)))
        self._grid_at, self._replans = state.step, state.replans

    def _log_echo(self, state: LoopState, xy: FloatArray) -> None:
        """The echo circles around the sensor, and the echo view of the record: z'(r), z(r)
        and a line at each echo (empty for a refused record, so that these entities have
        one row per measurement)."""
        rows, step, mm = self._rows, state.step, _mm(state)
        obs = state.observation
        signal: list[FloatArray] = []
        echoes: list[float] = []
        if obs is not None:
            if not self._axis_logged:
                self._axis(float(obs.r_grid[-1]))
            scale = ECHO_HEIGHT / max(float(np.max(obs.envelope)), 1e-300)
            r = obs.r_grid
            signal = [np.column_stack([r, scale * obs.correlation]),
                      np.column_stack([r, scale * obs.envelope])]
            if obs.first_echo is not None:
                echoes = [float(d) for d in obs.echoes]
                rows["metrics/first_echo_m"].add(step, mm, ([echoes[0]],))
        rows["world/echo"].add(step, mm, ([xy] * len(echoes), [np.array([d, d]) for d in echoes]))
        rows["echo/signal"].add(step, mm, (signal,))
        heights = ECHO_HEIGHT * (1.15 + 0.15 * np.arange(len(echoes)))   # labels apart
        rows["echo/echoes"].add(
            step, mm, ([np.array([[d, -ECHO_HEIGHT], [d, ECHO_HEIGHT]]) for d in echoes],),
            (list(np.column_stack([echoes, heights])),
             [f"{'d* ' if k == 0 else ''}{100 * d:.1f} cm" for k, d in enumerate(echoes)]))

    def _axis(self, r_max: float) -> None:
        """The echo view's r axis [m], once."""
        rr = self.rr
        ticks = np.arange(0.0, r_max + 1e-9, TICK)
        lines = [[[0.0, 0.0], [r_max, 0.0]]] + [[[t, 0.0], [t, -0.03]] for t in ticks]
        self.rec.log("echo/axis", rr.LineStrips2D(lines, colors=COLORS["axis"],
                                                  radii=rr.components.Radius.ui_points(0.5)),
                     rr.Points2D([[t, -0.06] for t in ticks], labels=[f"{t:g}" for t in ticks],
                                 colors=COLORS["axis"], radii=0.0), static=True)
        self._axis_logged = True

    def _changed(self, name: str, value: object) -> bool:
        """True when `value` is not the object logged last under `name` (the engine
        replaces, never mutates, the plan's objects; holding it keeps its identity)."""
        if self._seen.get(name) is value:
            return False
        self._seen[name] = value
        return True

    def _log_plan(self, state: LoopState, xy: FloatArray) -> None:
        """The plate outlines, frontiers, goal and planned path, when they change."""
        rr, rec = self.rr, self.rec
        plate, estimate, fr, goal = (state.plate_true, state.plate_estimate, state.frontiers,
                                     state.goal)
        logs: list[tuple[str, Any]] = []
        if plate is not None and self._changed("plate_true", plate):
            logs.append(("world/plate/true", rr.LineStrips2D([_ring(plate)])))
        if estimate is not None and self._changed("plate_estimate", estimate):
            logs.append(("world/plate/estimate", rr.LineStrips2D([_ring(estimate)])))
        if fr is not None and self._changed("frontiers", fr):
            valid = frontier_valid(fr, state.set_aside, state.spec)
            colors = np.where(valid[:, None], COLORS["valid"], COLORS["invalid"])
            logs.append(("world/frontiers", rr.Points2D(fr.xy, colors=colors.astype(np.uint8))))
        if goal is not None and self._changed("goal", goal):
            logs.append(("world/goal", rr.Points2D([goal])))
            logs.append(("world/plan", rr.LineStrips2D(
                [np.vstack([xy, *(state.waypoints or [goal])])])))
        if logs:
            self._at(state)
        for entity, archetype in logs:
            rec.log(entity, archetype)


def _packed(values: list[Any]) -> Any:
    """`values` as one array when they are arrays of one shape (Rerun's fast path)."""
    if values and all(isinstance(v, np.ndarray) for v in values) and len(
            {v.shape for v in values}) == 1:
        return np.stack(values)
    return values


def _mm(state: LoopState) -> int:
    """The distance travelled [mm], the `distance_mm` timeline."""
    return int(round(state.distance * 1000.0))
