"""Figures of an exploration run: Fig.-3.10-like snapshots and an animated GIF.

Never imported by the algorithms. `FrameRecorder` is a loop observer that keeps a bounded,
evenly thinned set of frames (grid crop, estimate, frontiers, goal, path) while the loop
runs; `plot_snapshot` draws one frame on a given axes and `write_gif` animates them with
matplotlib's PillowWriter.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from explorer.engine.explorer import LoopState  # noqa: E402
from explorer.planning.frontiers import extract_frontiers  # noqa: E402
from ugw_slam.core.geometry import Plate  # noqa: E402

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Frame:
    """One recorded step: the grid crop (extent in metres) and what Fig. 3.10 shows."""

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


class FrameRecorder:
    """Loop observer keeping at most ~2·max_frames frames, thinned evenly as the run grows."""

    def __init__(self, rho: float, max_frames: int = 20, view_margin: float = 0.3) -> None:
        self.rho = rho
        self.max_frames = max_frames
        self.view_margin = view_margin
        self.every = 1
        self.frames: list[Frame] = []
        self._window: tuple[slice, slice, tuple[float, float, float, float]] | None = None

    def _crop(self, state: LoopState) -> tuple[slice, slice, tuple[float, float, float, float]]:
        if self._window is None:
            spec = state.spec
            if state.plate_true is None:   # no true plate (the lab): the whole grid
                x0, y0 = spec.origin
                x1 = x0 + spec.shape[1] * spec.cell
                y1 = y0 + spec.shape[0] * spec.cell
            else:
                x0, y0, x1, y1 = state.plate_true.bounds
            m = self.view_margin
            ny, nx = spec.shape
            c0 = max(int((x0 - m - spec.origin[0]) // spec.cell), 0)
            c1 = min(int((x1 + m - spec.origin[0]) // spec.cell) + 1, nx)
            r0 = max(int((y0 - m - spec.origin[1]) // spec.cell), 0)
            r1 = min(int((y1 + m - spec.origin[1]) // spec.cell) + 1, ny)
            ext = (spec.origin[0] + c0 * spec.cell, spec.origin[0] + c1 * spec.cell,
                   spec.origin[1] + r0 * spec.cell, spec.origin[1] + r1 * spec.cell)
            self._window = (slice(r0, r1), slice(c0, c1), ext)
        return self._window

    def capture(self, state: LoopState) -> Frame:
        """A frame of the current state (frontiers recomputed from the grids)."""
        rows, cols, ext = self._crop(state)
        mapper = state.mapper
        fr = extract_frontiers(mapper.in_plate, mapper.radius, state.spec, self.rho)
        valid = fr.valid
        if state.set_aside is not None:
            valid = valid & ~state.set_aside[fr.rows, fr.cols]
        return Frame(state.step, state.distance, state.coverage,
                     mapper.probability[rows, cols].astype(np.float32), ext, state.plate_true,
                     state.plate_estimate, fr.xy, valid,
                     None if state.goal is None else np.array(state.goal),
                     np.array(state.trajectory, dtype=float).reshape(-1, 2))

    def __call__(self, state: LoopState) -> None:
        if (state.step - 1) % self.every:
            return
        self.frames.append(self.capture(state))
        if len(self.frames) >= 2 * self.max_frames:
            self.frames = self.frames[::2]
            self.every *= 2

    def finish(self, state: LoopState) -> None:
        """Make sure the final state is the last frame."""
        if not self.frames or self.frames[-1].step != state.step:
            self.frames.append(self.capture(state))


def _outline(plate: Plate) -> FloatArray:
    return np.vstack([plate.corners, plate.corners[:1]])


def plot_snapshot(ax: plt.Axes, frame: Frame) -> None:
    """Fig. 3.10: grid (white in-plate, grey unknown), true plate (black), estimate (red),
    valid (red) and invalid or set-aside (black) frontier points, goal (yellow), sensor path
    (blue)."""
    ax.imshow(frame.probability, origin="lower", extent=frame.extent, cmap="gray_r",
              vmin=0.0, vmax=1.0, interpolation="nearest")
    if frame.plate_true is not None:
        ax.plot(*_outline(frame.plate_true).T, "k-", lw=1.5, label="true plate")
    if frame.plate_estimate is not None:
        ax.plot(*_outline(frame.plate_estimate).T, "r-", lw=1.2, label="estimate M̂")
    f, v = frame.frontier_xy, frame.frontier_valid
    ax.plot(f[~v, 0], f[~v, 1], "k.", ms=2, label="invalid or set-aside frontier")
    ax.plot(f[v, 0], f[v, 1], "r.", ms=2, label="valid frontier")
    tr = frame.trajectory
    if len(tr):
        ax.plot(tr[:, 0], tr[:, 1], "-", color="tab:blue", lw=1)
        ax.plot(tr[-1, 0], tr[-1, 1], "o", color="tab:blue", ms=5, label="sensor")
    if frame.goal is not None:
        ax.plot(frame.goal[0], frame.goal[1], "o", color="gold", mec="k", ms=6, label="goal")
    ax.set_xlim(frame.extent[:2])
    ax.set_ylim(frame.extent[2:])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    area = "" if frame.coverage is None else f", coverage {frame.coverage:.0%}"
    ax.set_title(f"step {frame.step}: {frame.distance:.2f} m{area}", fontsize=9)


def save_snapshots(frames: list[Frame], out_dir: Path, count: int = 4) -> list[Path]:
    """PNG snapshots at `count` evenly spaced recorded steps (first and last included)."""
    if not frames:
        return []
    picks = sorted({int(round(k)) for k in np.linspace(0, len(frames) - 1, count)})
    paths = []
    for k in picks:
        fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
        plot_snapshot(ax, frames[k])
        ax.legend(loc="upper right", fontsize=6, framealpha=0.8)
        fig.tight_layout()
        path = out_dir / f"snapshot_step{frames[k].step:04d}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def write_gif(frames: list[Frame], path: Path, fps: int = 5, dpi: int = 50) -> None:
    """Animated GIF of the whole run, one recorded frame per image (artists are updated in
    place, so the cost per image is one redraw)."""
    if not frames:
        return
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=dpi)
    first = frames[0]
    image = ax.imshow(first.probability, origin="lower", extent=first.extent, cmap="gray_r",
                      vmin=0.0, vmax=1.0, interpolation="nearest")
    if first.plate_true is not None:
        ax.plot(*_outline(first.plate_true).T, "k-", lw=1.5)
    estimate, = ax.plot([], [], "r-", lw=1.2)
    invalid, = ax.plot([], [], "k.", ms=2)
    valid, = ax.plot([], [], "r.", ms=2)
    track, = ax.plot([], [], "-", color="tab:blue", lw=1)
    sensor, = ax.plot([], [], "o", color="tab:blue", ms=5)
    goal, = ax.plot([], [], "o", color="gold", mec="k", ms=6)
    ax.set_xlim(first.extent[:2])
    ax.set_ylim(first.extent[2:])
    ax.set_aspect("equal")
    title = ax.set_title("", fontsize=9)
    fig.tight_layout()

    def draw(k: int) -> list:
        f = frames[k]
        image.set_data(f.probability)
        estimate.set_data(*(_outline(f.plate_estimate).T if f.plate_estimate is not None
                            else ([], [])))
        v = f.frontier_valid
        invalid.set_data(f.frontier_xy[~v, 0], f.frontier_xy[~v, 1])
        valid.set_data(f.frontier_xy[v, 0], f.frontier_xy[v, 1])
        track.set_data(f.trajectory[:, 0], f.trajectory[:, 1])
        sensor.set_data(f.trajectory[-1:, 0], f.trajectory[-1:, 1])
        goal.set_data(*(([f.goal[0]], [f.goal[1]]) if f.goal is not None else ([], [])))
        area = "" if f.coverage is None else f", coverage {f.coverage:.0%}"
        title.set_text(f"step {f.step}: {f.distance:.2f} m{area}")
        return [image, estimate, invalid, valid, track, sensor, goal, title]

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
