"""Flags shared by the simulation subcommands (explore, benchmark): the simulated world;
and the viewer flags of explore, live and record.

`add_world_arguments` adds --plate, --start (with an optional heading), --heading, --grid,
--robot and --backend (all optional: a flag left out keeps the config file's value);
`world_overrides` turns the given ones into dotted `Config.replace` overrides. Malformed
values are usage errors (exit code 2). The choices of component flags are the names
registered for their role (`registered`). `add_view_arguments` adds --view and --save-view
(refused as usage errors without the `viz` extra) and `open_viewer` makes their viewer.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from explorer.cli.common import one_line, plate_overrides
from ugw_slam.core.errors import ConfigError, GeometryError, UgwError
from ugw_slam.core.geometry import parse_plate_spec
from ugw_slam.core.registry import registry

if TYPE_CHECKING:
    from explorer.experiments.viewer import RunViewer


def registered(role: str) -> tuple[str, ...]:
    """The component names registered for `role` (the choices of its flag)."""
    return registry(role).names()


def check_registered(option: str, names: Sequence[str], role: str) -> None:
    """ConfigError naming `option`, the unknown names and the known ones, if any of `names`
    is not registered for `role` (for comma lists such as --strategies)."""
    known = registered(role)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"{option}: unknown {', '.join(unknown)} (known: {', '.join(known)})")


def plate_spec(text: str) -> tuple[float, float, float, float, float]:
    """argparse type of --plate: 'WxH[:angle_deg[:x0,y0]]' → (W, H, angle_deg, x0, y0)."""
    try:
        return parse_plate_spec(text)
    except GeometryError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def start_spec(text: str) -> tuple[float, ...]:
    """argparse type of --start: 'X,Y' or 'X,Y,YAW_DEG' (metres, degrees; plate frame)."""
    parts = text.split(",")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected X,Y[,YAW_DEG] in metres and degrees, e.g. 0.2,0.2 or "
            "0.2,0.2,45") from None
    return values


def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("simulated world")
    g.add_argument("--plate", type=plate_spec, metavar="WxH[:ANGLE[:X0,Y0]]",
                   help="plate size [m], rotation [deg] and bottom-left corner in the world "
                        "[m] (default 1.7x1.0:0:0,0)")
    g.add_argument("--start", type=start_spec, metavar="X,Y[,YAW_DEG]",
                   help="sensor start in the plate frame, metres from the bottom-left corner "
                        "along its edges, and optionally the heading the robot is set down "
                        "with, degrees from the bottom edge (default 0.2,0.2; heading drawn "
                        "from the seed)")
    g.add_argument("--heading", type=float, metavar="DEG",
                   help="the heading alone, as the third value of --start")
    g.add_argument("--grid", choices=registered("grid"),
                   help="occupancy grid (ch. 3) or in-plate points grid (ch. 4)")
    g.add_argument("--robot", choices=registered("robot"), help="simulated robot")
    g.add_argument("--backend", choices=registered("backend"),
                   help="pose backend: ground-truth (tracker poses, the thesis) or, with "
                        "drifting odometry and no tracker, factor-graph, ekf, dead-reckoning")


def world_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Dotted config overrides for the world flags that were given."""
    out: dict[str, Any] = {}
    if args.plate is not None:
        out.update(plate_overrides(args.plate))
    if args.start is not None:
        out.update({"explorer.start_x": args.start[0], "explorer.start_y": args.start[1]})
        if len(args.start) == 3:
            out["explorer.start_heading_deg"] = args.start[2]
    if args.heading is not None:
        if args.start is not None and len(args.start) == 3 and args.start[2] != args.heading:
            raise ConfigError(f"--heading {args.heading:g} contradicts the heading "
                              f"{args.start[2]:g} of --start; give one")
        out["explorer.start_heading_deg"] = args.heading
    if args.grid is not None:
        out["explorer.grid"] = args.grid
    if args.robot is not None:
        out["robot.kind"] = args.robot
    if args.backend is not None:
        out["backend.kind"] = args.backend
    return out


class _NeedsViewer(argparse.Action):
    """--view / --save-view: a usage error naming the fix when Rerun is not installed, so
    that no run starts without the viewer it was asked for."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from explorer.experiments.viewer import rerun_missing

        missing = rerun_missing()
        if missing is not None:
            parser.error(f"{option_string}: {missing}")
        setattr(namespace, self.dest, True if self.nargs == 0 else values)


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    """--view and --save-view (explore, live, record; docs/viewer.md)."""
    g = parser.add_argument_group("viewer (Rerun; the viz extra)")
    g.add_argument("--view", action=_NeedsViewer, nargs=0, default=False,
                   help="show the run live in the Rerun viewer (spawned, or the one running)")
    g.add_argument("--save-view", action=_NeedsViewer, type=Path, metavar="FILE.rrd",
                   help="write the viewer's recording to FILE.rrd (open it with `rerun "
                        "FILE.rrd`; refused if it exists, unless --overwrite)")


def has_display() -> bool:
    """True when a window can be shown (an X11/Wayland display, or Windows/macOS)."""
    return sys.platform in ("win32", "darwin") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(args: argparse.Namespace, command: str) -> RunViewer | None:
    """The viewer --view / --save-view ask for, None without them. Without a display
    --view only says so on stderr; a --save-view file that exists (without --overwrite) or
    cannot be created is a UgwError."""
    spawn, save = bool(args.view), args.save_view
    if save is not None and save.exists() and not args.overwrite:
        raise UgwError(f"{save}: --save-view file exists; choose another or pass --overwrite")
    if spawn and not has_display():
        print(f"ugw {command}: --view: no display found (DISPLAY unset); not opening the "
              "viewer (--save-view FILE.rrd keeps the recording)", file=sys.stderr)
        spawn = False
    if not spawn and save is None:
        return None
    from explorer.experiments.viewer import RunViewer

    try:
        return RunViewer(command, spawn=spawn, save=save)
    except RuntimeError as exc:
        raise UgwError(f"viewer: {one_line(exc)}") from None
