"""Figures a reader understands without the code (issue 19, "Figures").

Every test asserts on the matplotlib objects a figure function made (or on the written
file): colorbars, legends off the data, the true plate under the estimate, the run in the
title, both paths of a SLAM run, the GIF size, text size and progress bar, the beamforming
map's colorbar and blank band, and the benchmark and stress plots.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image  # noqa: E402

import explorer.experiments.plots as plots  # noqa: E402
from explorer.experiments.metrics import common_distance_axis, coverage_bands  # noqa: E402
from explorer.experiments.oracle import OracleResult  # noqa: E402
from explorer.experiments.plots_benchmark import plot_coverage_bands  # noqa: E402
from explorer.experiments.plots_stress import plot_coverage, plot_min_edge  # noqa: E402
from explorer.sim.run import run_exploration  # noqa: E402
from ugw_slam.core.config import Config  # noqa: E402

SHORT = {"explorer.max_distance": 0.6}


class Run:
    """A short simulated exploration seen by a FrameRecorder, and its last state."""

    def __init__(self, config: Config, recorder: plots.FrameRecorder) -> None:
        self.config, self.recorder, self.states = config, recorder, []

        def observe(state: Any) -> None:
            if not self.states:
                self.states.append(state)
            recorder(state)

        self.result = run_exploration(config, observer=observe)
        self.state = self.states[0]


@pytest.fixture(scope="module")
def tracker_run() -> Run:
    config = Config().replace(**SHORT)
    return Run(config, plots.FrameRecorder(config.explorer.rho))


@pytest.fixture(scope="module")
def slam_run() -> Run:
    config = Config().replace(**SHORT, **{"backend.kind": "ekf",
                                          "explorer.strategy": "closest"}, seed=3)
    return Run(config, plots.FrameRecorder.for_run(config))


@pytest.fixture()
def saved(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure `Figure.savefig` is called on (what save_snapshots writes)."""
    figures: list[Figure] = []
    original = Figure.savefig

    def savefig(self: Figure, *args: Any, **kwargs: Any) -> Any:
        figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figures


def snapshots(run: Run, out: Path, saved: list[Figure], finish: bool = True) -> list[Figure]:
    if finish:
        run.recorder.finish(run.state)
    plots.save_snapshots(run.recorder.frames, out)
    assert saved
    return list(saved)


def data_axes(fig: Figure) -> Any:
    """The axes holding the grid image (not a colorbar's)."""
    return next(a for a in fig.axes if a.images and not hasattr(a, "_colorbar"))


def legends(fig: Figure) -> list[Any]:
    out = list(fig.legends)
    out += [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    return out


def labelled(ax: Any, text: str) -> list[Any]:
    return [ln for ln in ax.lines if text in ln.get_label()]


def bbox(artist: Any, fig: Figure) -> Any:
    if not isinstance(fig.canvas, FigureCanvasAgg):   # a figure pyplot has closed
        FigureCanvasAgg(fig)
    return artist.get_window_extent(fig.canvas.get_renderer())


# -- explore snapshots ----------------------------------------------------------------------
def test_snapshot_legend_lies_off_the_plate(tracker_run: Run, tmp_path: Path,
                                            saved: list[Figure]) -> None:
    for fig in snapshots(tracker_run, tmp_path, saved):
        ax = data_axes(fig)
        (leg,) = legends(fig)
        assert not bbox(leg, fig).overlaps(bbox(ax, fig))


def test_snapshot_grid_has_a_colorbar_with_its_meaning(tracker_run: Run, tmp_path: Path,
                                                       saved: list[Figure]) -> None:
    for fig in snapshots(tracker_run, tmp_path, saved):
        bar = data_axes(fig).images[0].colorbar
        assert bar is not None
        label = bar.ax.get_ylabel()
        assert "P(" in label and "outside" in label
        ticks = " ".join(t.get_text() for t in bar.ax.get_yticklabels())
        assert "in-plate" in ticks and "unknown" in ticks


def test_snapshot_path_has_a_legend_entry(tracker_run: Run, tmp_path: Path,
                                          saved: list[Figure]) -> None:
    for fig in snapshots(tracker_run, tmp_path, saved):
        (leg,) = legends(fig)
        texts = [t.get_text() for t in leg.get_texts()]
        assert any("sensor path" in t for t in texts), texts


def test_true_plate_is_drawn_visibly_under_the_estimate(tracker_run: Run, tmp_path: Path,
                                                        saved: list[Figure]) -> None:
    fig = snapshots(tracker_run, tmp_path, saved)[-1]
    ax = data_axes(fig)
    (true,), (est,) = labelled(ax, "true plate"), labelled(ax, "estimate M")
    assert true.get_linewidth() > 1.5 * est.get_linewidth()
    assert true.get_zorder() < est.get_zorder()
    assert est.get_linestyle() in ("--", "-.", ":")
    assert true.get_color() in ("k", "black") and len(est.get_xdata()) == 5


def test_final_frame_shows_no_goal_once_the_run_stopped(tracker_run: Run, tmp_path: Path,
                                                        saved: list[Figure]) -> None:
    assert tracker_run.state.goal is not None  # the engine keeps its last goal
    figs = snapshots(tracker_run, tmp_path, saved)
    assert tracker_run.recorder.frames[-1].goal is None
    assert all(not len(ln.get_xdata()) for ln in labelled(data_axes(figs[-1]), "goal"))
    assert any(len(ln.get_xdata()) for f in figs[:-1] for ln in labelled(data_axes(f), "goal"))
    rec = plots.FrameRecorder(tracker_run.config.explorer.rho)
    rec(tracker_run.state)
    rec.finish(tracker_run.state, "no_valid_frontier")
    assert len(rec.frames) == 1 and rec.frames[-1].goal is None
    fig = plots.snapshot_figure(rec.frames[-1])
    assert "stopped: no_valid_frontier" in data_axes(fig).get_title()


def test_snapshot_title_names_strategy_backend_and_seed(slam_run: Run, tmp_path: Path,
                                                        saved: list[Figure]) -> None:
    for fig in snapshots(slam_run, tmp_path, saved):
        title = fig.get_suptitle()
        assert "closest" in title and "ekf" in title and "seed 3" in title
        assert data_axes(fig).get_title().startswith("step ")  # as the live window reads it


def test_slam_snapshot_shows_the_estimated_and_the_true_path(slam_run: Run, tmp_path: Path,
                                                             saved: list[Figure]) -> None:
    fig = snapshots(slam_run, tmp_path, saved)[-1]
    ax = data_axes(fig)
    (est,), (true,) = labelled(ax, "estimated sensor path"), labelled(ax, "true sensor path")
    believed = np.array(slam_run.state.mapper.positions)
    np.testing.assert_allclose(np.column_stack(est.get_data()), believed)
    np.testing.assert_allclose(np.column_stack(true.get_data()),
                               np.array(slam_run.state.trajectory))
    assert not np.allclose(believed, np.array(slam_run.state.trajectory)[-len(believed):])
    # a ground-truth run has one path, the true one
    assert not plots.FrameRecorder.for_run(Config()).estimated_path


# -- the GIF ----------------------------------------------------------------------------------
@pytest.fixture()
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure an Agg canvas renders."""
    figures: list[Figure] = []
    original = FigureCanvasAgg.draw

    def draw(self: FigureCanvasAgg) -> None:
        figures.append(self.figure)
        original(self)

    monkeypatch.setattr(FigureCanvasAgg, "draw", draw)
    return figures


def test_gif_is_wide_with_readable_uncut_labels(tracker_run: Run, tmp_path: Path,
                                                drawn: list[Figure]) -> None:
    tracker_run.recorder.finish(tracker_run.state)
    frames = tracker_run.recorder.frames
    path = tmp_path / "exploration.gif"
    plots.write_gif(frames, path)
    with Image.open(path) as im:
        assert im.size[0] >= 800
        assert im.n_frames == len(frames)
    fig = drawn[-1]
    renderer = fig.canvas.get_renderer()
    whole = fig.bbox
    ax = data_axes(fig)
    texts = [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.get_xticklabels(),
             *ax.get_yticklabels()]
    for t in texts:
        if not t.get_visible() or not t.get_text():
            continue
        assert t.get_fontsize() * fig.dpi / 72 >= 10, t.get_text()   # ≥ 10 px tall
        box = t.get_window_extent(renderer)
        assert whole.x0 <= box.x0 and box.x1 <= whole.x1 and box.y1 <= whole.y1, t.get_text()


def test_gif_writing_shows_a_progress_bar(tracker_run: Run, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    frames = tracker_run.recorder.frames[:6]
    plots.write_gif(frames, tmp_path / "a.gif", progress=True)
    err = capsys.readouterr().err
    assert "writing a.gif" in err and f"/{len(frames)} " in err and "frame/s" in err
    plots.write_gif(frames, tmp_path / "b.gif")
    assert capsys.readouterr().err == ""


# -- the beamforming map --------------------------------------------------------------------
def test_beamforming_map_has_a_colorbar_and_explains_its_blank_band() -> None:
    from mapping_synth import lawnmower_world, synthetic_observation

    from ugw_slam.core.geometry import Plate
    from ugw_slam.mapping.grid import GridSpec
    from ugw_slam.mapping.mapper import PlateMapper
    from ugw_slam.plotting.mapping import plot_beamforming_map

    plate = Plate.rectangle(0.9, 0.6, 0.2, (0.0, 0.0))
    pts = lawnmower_world(0.9, 0.6, np.rad2deg(0.2), (0.0, 0.0), step=0.15, lane=0.2)
    mapper = PlateMapper(Config(), GridSpec.around(pts[0], 1.2, 0.01))
    rng = np.random.default_rng(0)
    for p in pts:
        mapper.update(p, synthetic_observation(plate, p, rng))
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    plot_beamforming_map(ax, mapper.beamforming, mapper.filtered_map(), mapper.estimate(),
                         blind_range=0.12)
    bar = ax.images[0].colorbar
    assert bar is not None and "[" in bar.ax.get_xlabel() + bar.ax.get_ylabel()
    leg = ax.get_legend()
    text = " ".join(t.get_text() for t in leg.get_texts())
    assert "= 0" in text and "in-plate" in text and "blind range" in text and "12" in text
    fig.canvas.draw()
    assert not bbox(leg, fig).overlaps(bbox(ax, fig))
    plt.close(fig)


def test_grid_figure_has_a_colorbar_and_the_true_plate_under_the_estimate() -> None:
    from ugw_slam.core.geometry import Plate
    from ugw_slam.mapping.grid import GridSpec
    from ugw_slam.mapping.rectangle import RectangleEstimate
    from ugw_slam.plotting.mapping import plot_grid

    spec = GridSpec.around((0.5, 0.5), 1.0, 0.02)
    plate = Plate.rectangle(1.0, 0.8, 0.0, (0.0, 0.0))
    est = RectangleEstimate(plate, 1.0, 0.0, np.array([1.0, 0.8, 0.0, 0.0]))
    fig, ax = plt.subplots(layout="constrained")
    plot_grid(ax, np.full(spec.shape, 0.5), spec, plate_true=plate, estimate=est,
              path=[[0.2, 0.2], [0.4, 0.3]])
    assert ax.images[0].colorbar is not None
    true, estimate = ax.patches[0], ax.patches[1]
    assert true.get_linewidth() > estimate.get_linewidth()
    assert true.get_zorder() < estimate.get_zorder() and estimate.get_linestyle() == "--"
    fig.canvas.draw()
    assert not bbox(ax.get_legend(), fig).overlaps(bbox(ax, fig))
    plt.close(fig)


# -- benchmark and stress -------------------------------------------------------------------
def bench_bands() -> tuple[dict, dict]:
    rng = np.random.default_rng(0)
    traces = {"proposed": [], "closest": []}
    for name, runs, length in (("proposed", 3, 4.0), ("closest", 2, 12.345)):
        for k in range(runs):
            d = np.linspace(0.0, length - 0.1 * k, 60)
            traces[name].append((d, np.minimum(0.95, 0.9 * d / 1.5 + 0.01 * rng.random())))
    axis = common_distance_axis([t for ts in traces.values() for t in ts], 0.02)
    bands = {s: coverage_bands(ts, axis) for s, ts in traces.items()}
    oracle = {t: OracleResult(t, 0.8 + t, None, t, np.zeros((0, 2)), np.zeros(2), 0.15, 1)
              for t in (0.7, 0.8, 0.83)}
    return bands, oracle


def test_common_axis_reaches_the_end_of_the_longest_run() -> None:
    traces = [([0.0, 1.0], [0.1, 0.5]), ([0.0, 12.345], [0.2, 0.9])]
    axis = common_distance_axis(traces, 0.02)
    assert axis[-1] >= 12.345 and axis[-2] < 12.345
    b = coverage_bands(traces, axis)
    assert b.n_runs == 2 and b.to_json()["n_runs"] == 2
    np.testing.assert_allclose(b.mean[-1], 0.7)   # the short run holds its last coverage


def test_benchmark_axis_spans_the_longest_run_and_counts_runs() -> None:
    bands, oracle = bench_bands()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_coverage_bands(ax, bands, oracle)
    assert ax.get_xlim()[1] >= 12.345
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("proposed (3 runs") for t in labels), labels
    assert any(t.startswith("closest (2 runs") for t in labels), labels
    marks = {t.get_text() for a in (ax, *ax.child_axes) for t in a.texts}   # or in the zoom
    assert {"c70", "c80", "c83"} <= marks, marks
    fig.tight_layout()
    fig.canvas.draw()
    assert not bbox(ax.get_legend(), fig).overlaps(bbox(ax, fig))
    plt.close(fig)


def test_stress_legends_lie_off_the_data_and_name_the_margin() -> None:
    rng = np.random.default_rng(0)
    labels = ["none", "tag_noise 0.02 m", "tag_jump 0.2 m"]
    edges = {s: [list(0.1 + 0.1 * rng.random(5)) for _ in labels] for s in ("proposed", "closest")}
    cover = {s: list(0.8 + 0.1 * rng.random(3)) for s in ("proposed", "closest")}
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.5), sharey=True)
    plot_min_edge(axes[0], labels, edges, 0.1)
    plot_coverage(axes[1], labels, cover)
    fig.tight_layout()
    fig.canvas.draw()
    for ax in axes:
        assert not bbox(ax.get_legend(), fig).overlaps(bbox(ax, fig))
        assert "[" in ax.get_xlabel()
    texts = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert any("safety margin" in t and "10 cm" in t for t in texts), texts
    plt.close(fig)
