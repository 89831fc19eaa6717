"""Figures of an exploration run: Fig.-3.10-like snapshots and an animated GIF.

Never imported by the algorithms. `FrameRecorder` is a loop observer that keeps a bounded,
evenly thinned set of frames (grid crop, estimate, frontiers, goal, paths) while the loop
runs; `FrameRecorder.for_run` names the run (strategy, backend, seed) in every title and,
for a SLAM backend, records the estimated sensor path too. `plot_snapshot` draws one frame
on a given axes, `snapshot_figure` makes the whole figure (colorbar, legend beside the
data), `save_snapshots` writes PNGs and `write_gif` animates the frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.image import AxesImage  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from explorer.engine.explorer import LoopState  # noqa: E402
from explorer.planning.frontiers import extract_frontiers  # noqa: E402
from ugw_slam.core.config import Config  # noqa: E402
from ugw_slam.core.geometry import Plate  # noqa: E402
from ugw_slam.mapping.grid import block  # noqa: E402

FloatArray = NDArray[np.float64]

#: figure layout [in]: the largest plate view (width, height); the margins left, below and
#: above it; the colorbar (with its gap) and the room for its labels; the legend's width;
#: the smallest figure (the GIF at 100 dpi is at least 900 px wide)
VIEW = (5.0, 4.0)
MARGIN = (0.8, 0.6, 0.68)
BAR = (0.35, 1.35)
LEGEND_WIDTH = 2.5
MIN_WIDTH, MIN_HEIGHT = 9.0, 3.2
GRID_LABEL = "grid value: P(cell outside the plate)"
GRID_TICKS = {0.0: "0 in-plate", 0.5: "0.5 unknown", 1.0: "1 outside"}


@dataclass(frozen=True)
class Frame:
    """One recorded step: the grid crop (extent in metres), what Fig. 3.10 shows, the run's
    label, and `stopped` (None while the run goes on; the stop reason, or "", at its end)."""

    step: int
    distance: float
    coverage: float | None
    probability: NDArray[np.float32]
    extent: tuple[float, float, float, float]
    plate_true: Plate | None
    plate_estimate: Plate | None
    frontier_xy: FloatArray
    frontier_valid: NDArray[np.bool_]
    goal: FloatArray | None
    trajectory: FloatArray
    path_estimate: FloatArray | None = None
    label: str = ""
    stopped: str | None = None


def run_label(config: Config) -> str:
    """The run as the titles name it: strategy, pose backend, grid and seed."""
    return (f"{config.explorer.strategy} strategy, {config.backend.kind} poses, "
            f"{config.explorer.grid} grid, seed {config.seed}")


class FrameRecorder:
    """Loop observer keeping at most ~2·max_frames frames, thinned evenly as the run grows.

    `label` goes into every frame's title; with `estimated_path` each frame also holds the
    believed sensor positions the maps were built at (`state.mapper.positions`)."""

    def __init__(self, rho: float, max_frames: int = 20, view_margin: float = 0.3, *,
                 label: str = "", estimated_path: bool = False) -> None:
        self.rho = rho
        self.max_frames = max_frames
        self.view_margin = view_margin
        self.label = label
        self.estimated_path = estimated_path
        self.every = 1
        self.frames: list[Frame] = []
        self._window: tuple[float, float, float, float] | None = None

    @classmethod
    def for_run(cls, config: Config, max_frames: int = 20) -> FrameRecorder:
        """A recorder titled with `run_label(config)`, with the estimated path for SLAM."""
        return cls(config.explorer.rho, max_frames, label=run_label(config),
                   estimated_path=config.backend.kind != "ground-truth")

    def _crop(self, state: LoopState) -> tuple[tuple[int, int], tuple[int, int],
                                               tuple[float, float, float, float]]:
        """Rows, columns (of the grid now, maybe past its border) and extent of the view: the
        true plate and `view_margin` around it, fixed in the world for the whole run; with
        no true plate (the lab), the whole grid as it is now."""
        spec = state.spec
        if state.plate_true is None:
            x0, x1, y0, y1 = spec.extent
        else:
            if self._window is None:
                bx0, by0, bx1, by1 = state.plate_true.bounds
                m = self.view_margin
                self._window = (bx0 - m, bx1 + m, by0 - m, by1 + m)
            x0, x1, y0, y1 = self._window
        c0 = int(np.floor((x0 - spec.origin[0]) / spec.cell + 1e-9))
        c1 = int(np.ceil((x1 - spec.origin[0]) / spec.cell - 1e-9))
        r0 = int(np.floor((y0 - spec.origin[1]) / spec.cell + 1e-9))
        r1 = int(np.ceil((y1 - spec.origin[1]) / spec.cell - 1e-9))
        ext = (spec.origin[0] + c0 * spec.cell, spec.origin[0] + c1 * spec.cell,
               spec.origin[1] + r0 * spec.cell, spec.origin[1] + r1 * spec.cell)
        return (r0, r1), (c0, c1), ext

    def capture(self, state: LoopState) -> Frame:
        """A frame of the current state (frontiers recomputed from the grids)."""
        rows, cols, ext = self._crop(state)
        mapper = state.mapper
        fr = extract_frontiers(mapper.in_plate, mapper.radius, state.spec, self.rho)
        valid = fr.valid
        if state.set_aside is not None:
            valid = valid & ~state.set_aside[fr.rows, fr.cols]
        believed = (np.array(mapper.positions, dtype=float).reshape(-1, 2)
                    if self.estimated_path else None)
        return Frame(state.step, state.distance, state.coverage,
                     block(mapper.probability.astype(np.float32), rows, cols, 0.5), ext,
                     state.plate_true,
                     state.plate_estimate, fr.xy, valid,
                     None if state.goal is None else np.array(state.goal),
                     np.array(state.trajectory, dtype=float).reshape(-1, 2), believed,
                     self.label)

    def __call__(self, state: LoopState) -> None:
        if (state.step - 1) % self.every:
            return
        self.frames.append(self.capture(state))
        if len(self.frames) >= 2 * self.max_frames:
            self.frames = self.frames[::2]
            self.every *= 2

    def finish(self, state: LoopState, stopped_because: str = "") -> None:
        """Make the state after the run the last frame: no goal (none is pursued any more),
        the stop reason in its title."""
        final = replace(self.capture(state), goal=None, stopped=stopped_because)
        if self.frames and self.frames[-1].step == state.step:
            self.frames[-1] = final
        else:
            self.frames.append(final)


def _outline(plate: Plate | None) -> tuple[FloatArray, FloatArray]:
    if plate is None:
        return np.empty(0), np.empty(0)
    ring = np.vstack([plate.corners, plate.corners[:1]])
    return ring[:, 0], ring[:, 1]


def _title(frame: Frame) -> str:
    area = "" if frame.coverage is None else f", coverage {frame.coverage:.0%}"
    end = ("" if frame.stopped is None
           else f" (stopped: {frame.stopped})" if frame.stopped else " (end of run)")
    return f"step {frame.step}: {frame.distance:.2f} m{area}{end}"


class _Artists:
    """The artists of one snapshot, made once on `ax` and updated per frame (the GIF redraws
    only these). The true plate is wide and black under the dashed red estimate."""

    def __init__(self, ax: Axes, first: Frame,
                 view: tuple[float, float, float, float] | None = None) -> None:
        self.ax = ax
        view = first.extent if view is None else view
        self.image = ax.imshow(first.probability, origin="lower", extent=first.extent,
                               cmap="gray_r", vmin=0.0, vmax=1.0, interpolation="nearest")
        known = first.plate_true is not None
        both = first.path_estimate is not None

        def line(fmt: str, label: str, **kw: object) -> Line2D:
            return ax.plot([], [], fmt, label=label, **kw)[0]

        self.plate_true = line("-", "true plate", color="black", lw=3.5, zorder=3)
        self.estimate = line("--", "estimate M̂", color="red", lw=1.5, zorder=4)
        self.invalid = line(".", "invalid or set-aside frontier", color="tab:purple", ms=3,
                            zorder=5)
        self.valid = line(".", "valid frontier", color="red", ms=3, zorder=5)
        self.path = line("-", "true sensor path" if known and both
                         else "sensor path (true)" if known else "sensor path",
                         color="tab:blue", lw=1.2, zorder=6)
        self.path_estimate = line("--", "estimated sensor path", color="tab:orange", lw=1.2,
                                  zorder=6)
        self.sensor = line("o", "sensor", color="tab:blue", ms=6, zorder=7)
        self.goal = line("o", "goal", color="gold", mec="black", ms=8, zorder=8)
        self.lines = [self.plate_true, self.estimate, self.invalid, self.valid, self.path,
                      self.path_estimate, self.sensor, self.goal]
        ax.set_xlim(view[:2])
        ax.set_ylim(view[2:])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")

    def update(self, f: Frame) -> None:
        self.image.set_data(f.probability)
        self.image.set_extent(f.extent)
        self.plate_true.set_data(*_outline(f.plate_true))
        self.estimate.set_data(*_outline(f.plate_estimate))
        v = f.frontier_valid
        self.invalid.set_data(f.frontier_xy[~v, 0], f.frontier_xy[~v, 1])
        self.valid.set_data(f.frontier_xy[v, 0], f.frontier_xy[v, 1])
        self.path.set_data(f.trajectory[:, 0], f.trajectory[:, 1])
        est = f.path_estimate if f.path_estimate is not None else np.empty((0, 2))
        self.path_estimate.set_data(est[:, 0], est[:, 1])
        self.sensor.set_data(f.trajectory[-1:, 0], f.trajectory[-1:, 1])
        goal = f.goal if f.goal is not None else np.empty(0)
        self.goal.set_data(goal[:1], goal[1:])
        self.ax.set_title(_title(f), fontsize=11, x=0.0, ha="left")

    def shown(self) -> list[Line2D]:
        """The lines holding data now."""
        return [ln for ln in self.lines if len(ln.get_xdata())]


def plot_snapshot(ax: Axes, frame: Frame) -> AxesImage:
    """Fig. 3.10 on `ax`: grid (white in-plate, grey unknown, black outside), true plate
    (wide black) under the estimate (dashed red), valid (red) and invalid or set-aside (purple)
    frontier points, sensor path (blue; the estimated one dashed orange), goal (yellow). The
    run's label becomes the figure's suptitle. Returns the grid image (for a colorbar)."""
    artists = _Artists(ax, frame)
    artists.update(frame)
    if frame.label:
        ax.figure.suptitle(frame.label, fontsize=12)
    return artists.image


def _layout(extent: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """(figure width, height, view width, view height) [in] for a plate view of `extent`."""
    x0, x1, y0, y1 = extent
    aspect = (y1 - y0) / (x1 - x0)
    w = min(VIEW[0], VIEW[1] / aspect)
    h = w * aspect
    width = max(MARGIN[0] + w + BAR[0] + BAR[1] + LEGEND_WIDTH, MIN_WIDTH)
    return width, max(MARGIN[1] + h + MARGIN[2], MIN_HEIGHT), w, h


def _figure(frames: list[Frame], dpi: float) -> tuple[Figure, _Artists]:
    """The figure of frames[0]: the plate view at its aspect ratio, a colorbar as tall, and
    right of it the legend of every line that holds data in any of `frames` (a fixed
    layout, so the GIF lays it out once)."""
    ext = np.array([f.extent for f in frames])   # the lab's view grows with its grid
    view = (ext[:, 0].min(), ext[:, 1].max(), ext[:, 2].min(), ext[:, 3].max())
    width, height, w, h = _layout(view)
    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    left, bottom = MARGIN[0] / width, MARGIN[1] / height
    ax = fig.add_axes((left, bottom, w / width, h / height))
    cax = fig.add_axes(((MARGIN[0] + w + 0.15) / width, bottom, (BAR[0] - 0.15) / width,
                        h / height))
    artists = _Artists(ax, frames[0], view)
    shown: dict[Line2D, None] = {}
    for f in frames[::-1]:   # ends on frames[0]
        artists.update(f)
        shown.update(dict.fromkeys(artists.shown()))
    bar = fig.colorbar(artists.image, cax=cax, label=GRID_LABEL)
    bar.set_ticks(list(GRID_TICKS), labels=list(GRID_TICKS.values()))
    handles = [ln for ln in artists.lines if ln in shown]
    fig.legend(handles=handles, loc="center left", fontsize=9, markerscale=1.5,
               bbox_to_anchor=((MARGIN[0] + w + BAR[0] + BAR[1]) / width, bottom + h / height / 2))
    if frames[0].label:
        fig.suptitle(frames[0].label, x=left, y=1.0 - 0.1 / height, ha="left", va="top",
                     fontsize=12)
    return fig, artists


def snapshot_figure(frame: Frame, dpi: float = 110) -> Figure:
    """One frame as a whole figure: the snapshot, the grid colorbar and the legend."""
    return _figure([frame], dpi)[0]


def save_snapshots(frames: list[Frame], out_dir: Path, count: int = 4) -> list[Path]:
    """PNG snapshots at `count` evenly spaced recorded steps (first and last included)."""
    if not frames:
        return []
    picks = sorted({int(round(k)) for k in np.linspace(0, len(frames) - 1, count)})
    paths = []
    for k in picks:
        path = out_dir / f"snapshot_step{frames[k].step:04d}.png"
        snapshot_figure(frames[k]).savefig(path)
        paths.append(path)
    return paths


def write_gif(frames: list[Frame], path: Path, fps: int = 5, dpi: int = 100,
              progress: bool = False) -> None:
    """Animated GIF of the whole run, one recorded frame per image, 9 in × dpi wide (900 px).

    The axes, colorbar and legend are rendered once; each image restores that background
    and redraws only the changing artists. `progress` shows a tqdm bar of the images."""
    from PIL import Image
    from tqdm import tqdm

    if not frames:
        return
    fig, artists = _figure(frames, dpi)
    canvas = fig.canvas
    canvas.draw()                       # lays the figure out once
    fig.set_layout_engine("none")
    ax = artists.ax
    moving = [artists.image, *artists.lines, *ax.spines.values(), ax.title]
    for a in moving:
        a.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for a in moving:
        a.set_visible(True)
    images: list[Image.Image] = []
    for f in tqdm(frames, desc=f"writing {Path(path).name}", unit="frame",
                  disable=not progress, leave=False):
        artists.update(f)
        canvas.restore_region(background)
        for a in moving:
            ax.draw_artist(a)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
        # octree: ~7 ms an image, every colour within 42/765 of the original (median cut
        # loses small saturated marks at ~45 ms)
        images.append(rgb.quantize(method=Image.Quantize.FASTOCTREE))
    images[0].save(path, save_all=True, append_images=images[1:], duration=1000 // fps,
                   loop=0)
