"""`ugw live`: the exploration loop on the adapters, recording a dataset as it goes.

All adapters are simulated unless `--lab FILE.toml` names real ones (docs/hardware.md).
Writes into --out: result.json (the `ugw explore` schema plus the recording: dataset,
measurements_recorded, in_plate_area_m2, acquisition_faults, stop_detail), config.toml,
dataset.h5 (or --dataset PATH), history.h5 (explorer.experiments.history) and Fig.-3.10
snapshots (snapshot_stepNNNN.png). A tqdm line
shows coverage (or, in the lab, the estimated in-plate area), measurements and the current
goal; `--plot` opens a live map window when a display exists, `--view` / `--save-view
FILE.rrd` the Rerun viewer (docs/viewer.md). Ctrl-C or SIGTERM stops the
robot, closes the dataset, writes result.json and exits with 130; a fault stop
(`explorer.engine.result.FAULT_STOPS`) does the same and exits with 3 (docs/hardware.md,
"Live loop").
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from explorer.cli.options import (
    add_view_arguments,
    add_world_arguments,
    has_display,
    open_viewer,
    registered,
    world_overrides,
)
from ugw_slam.core.config import Config

NAME = "live"
HELP = "the live loop: explore through the adapters (simulated by default) and record a dataset"

#: interactive matplotlib backends tried, in order, for the live map window
WINDOW_BACKENDS = ("QtAgg", "TkAgg", "GTK4Agg", "GTK3Agg", "MacOSX")


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """--lab, --dataset, --plot, --no-figures, --view, --save-view (shared with `ugw
    record`)."""
    g = parser.add_argument_group("live loop")
    g.add_argument("--lab", type=Path, metavar="FILE.toml",
                   help="lab TOML choosing real adapters ([lab] acquisition/pose/robot); "
                        "default: all simulated on the --plate world")
    g.add_argument("--dataset", type=Path, metavar="PATH.h5",
                   help="dataset file to record (default OUT/dataset.h5; refused if it "
                        "exists, unless --overwrite)")
    g.add_argument("--plot", action="store_true",
                   help="live map window (only when a display exists)")
    g.add_argument("--no-figures", action="store_true", help="skip the PNG snapshots")
    add_view_arguments(parser)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_world_arguments(parser)
    parser.add_argument("--strategy", choices=registered("strategy"),
                        help="goal selection (default proposed)")
    add_live_arguments(parser)


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out = world_overrides(args)
    if getattr(args, "strategy", None) is not None:
        out["explorer.strategy"] = args.strategy
    return out


class LiveWindow:
    """Interactive map window: the Fig.-3.10 snapshot (explorer.experiments.plots) every `every`
    measurements. Open it with `LiveWindow.open`, which returns None without a display."""

    def __init__(self, recorder: Any, plt: Any, every: int) -> None:
        self.recorder, self.plt, self.every = recorder, plt, every
        self.fig, self.ax = plt.subplots(figsize=(7, 4.5))
        plt.show(block=False)

    @classmethod
    def open(cls, recorder: Any, every: int = 5) -> LiveWindow | None:
        import matplotlib.pyplot as plt

        if not has_display():
            print("--plot: no display found (DISPLAY unset); writing the figures only",
                  file=sys.stderr)
            return None
        for backend in WINDOW_BACKENDS:
            try:
                plt.switch_backend(backend)
                return cls(recorder, plt, every)
            except Exception:  # noqa: BLE001 - missing toolkit or unreachable display
                continue
        print("--plot: no interactive matplotlib backend works here "
              f"(tried {', '.join(WINDOW_BACKENDS)}); writing the figures only",
              file=sys.stderr)
        plt.switch_backend("Agg")
        return None

    def __call__(self, state: Any) -> None:
        if state.step % self.every:
            return
        from explorer.experiments.plots import plot_snapshot

        self.ax.clear()
        plot_snapshot(self.ax, self.recorder.capture(state))
        self.fig.canvas.draw_idle()
        self.plt.pause(0.001)

    def close(self) -> None:
        self.plt.close(self.fig)
        self.plt.switch_backend("Agg")


class _SigtermAsInterrupt:
    """While active, SIGTERM raises KeyboardInterrupt (like Ctrl-C) and SIGINT has Python's
    default handler even if the parent process ignored it."""

    def __enter__(self) -> _SigtermAsInterrupt:
        def interrupt(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt

        self._old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
        signal.signal(signal.SIGTERM, interrupt)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)


def run_live(args: argparse.Namespace, config: Config, out: Path, command: str,
             goals: Callable[[bool], np.ndarray] | None = None) -> int:
    """Shared body of `ugw live` (goals None: explore) and `ugw record` (goals(simulated) →
    sensor goals in the loop's frame)."""
    import explorer.experiments.plots as plots
    from explorer.cli.common import EXIT_OK, exit_code, write_result
    from explorer.experiments.history import HISTORY_FILE, HistoryWriter
    from explorer.live import LiveRun, lab_adapters
    from ugw_slam.io.adapters.lab import LabSettings

    lab = LabSettings.from_toml(args.lab) if args.lab is not None else None
    dataset = args.dataset if args.dataset is not None else out / "dataset.h5"
    recorder = plots.FrameRecorder.for_run(config)
    viewer = open_viewer(args, command)
    window = LiveWindow.open(recorder) if args.plot else None
    history: HistoryWriter | None = None   # once the adapters' sensor offset is known

    def observe(state: Any) -> None:
        if not args.no_figures:
            recorder(state)
        if window is not None:
            window(state)
        if viewer is not None:
            viewer(state)
        if history is not None:
            history(state)

    with _SigtermAsInterrupt():
        adapters = lab_adapters(config, lab) if lab is not None else None
        try:
            path = None if goals is None else goals(adapters is None)  # refused before motion
            run = LiveRun(config, dataset, adapters=adapters, observer=observe,
                          overwrite=args.overwrite)
        except BaseException:
            if adapters is not None:
                adapters.close()
            raise
        history = HistoryWriter(out / HISTORY_FILE, config, run.adapters.sensor_offset, command)
        t0 = time.perf_counter()
        try:
            result = run.run(progress=True) if path is None else run.record(path, progress=True)
        finally:
            if viewer is not None:
                viewer.close(run.state)
        wall = time.perf_counter() - t0
    if window is not None:
        window.close()
    history.finish(run.state, result.stopped_because)
    data = result.to_json()
    data["wall_time_s"] = round(wall, 3)
    write_result(out / "result.json", data)
    snapshots = []
    if not args.no_figures:
        recorder.finish(run.state, result.stopped_because)
        snapshots = plots.save_snapshots(recorder.frames, out)
    e = result.exploration
    where = "" if not e.sensor_xy else " at sensor ({:.3f}, {:.3f}) m".format(*e.sensor_xy[-1])
    area = (f"coverage {data['coverage']:.1%}" if result.plate_known
            else f"estimated in-plate area {result.in_plate_area_m2:.2f} m²")
    print(f"ugw {command}: {result.adapters} adapters, {area}, {e.steps} measurements, "
          f"{data['distance_m']:.2f} m in {wall:.1f} s; wrote {out / 'result.json'}, "
          f"{len(snapshots)} snapshots")
    print(f"ugw {command}: stopped ({result.stopped_because}) after {result.measurements} "
          f"measurements and {data['distance_m']:.2f} m{where}; dataset {result.dataset}")
    code = exit_code(result.stopped_because)
    if code != EXIT_OK:
        detail = f": {result.stop_detail}" if result.stop_detail else ""
        print(f"ugw {command}: {result.stopped_because}{detail} (exit code {code})",
              file=sys.stderr)
    return code


def run(args: argparse.Namespace, config: Config, out: Path) -> int:
    return run_live(args, config, out, NAME)
