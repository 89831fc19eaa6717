"""The `ugw` command: a thin dispatcher over the subcommand modules.

Subcommand modules keep their top-level imports light (numpy, the config) and import the
heavy machinery (gtsam, Dask, OpenCV) inside `run`, so `ugw --help` stays fast.
"""

from __future__ import annotations

import os

# One BLAS thread per process (docs/decisions.md). Set before numpy is imported; a value
# the user exported wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402

from explorer.cli.common import (  # noqa: E402
    add_common_arguments,
    one_line_usage_errors,
    run_command,
)

#: (name, module, one-line help). Each module follows `explorer.cli.common.Subcommand`.
SUBCOMMANDS: list[tuple[str, str, str]] = [
    ("benchmark", "explorer.cli.benchmark",
     "Monte-Carlo comparison of strategies (c_X tables, coverage bands, physical bound)"),
    ("calibrate", "explorer.cli.calibrate",
     "estimate the propagation model of a recorded dataset (velocities, thickness, transducer, "
     "attenuation) with uncertainties, as a TOML for --config"),
    ("dispersion", "explorer.cli.dispersion",
     "A0/S0 phase and group velocity curves (Rayleigh–Lamb) as PNG and CSV"),
    ("echo", "explorer.cli.echo",
     "simulate one pulse-echo record and detect its first echo (like Fig. 3.9)"),
    ("explore", "explorer.cli.explore",
     "autonomous frontier exploration of a simulated plate (the main job)"),
    ("export", "explorer.cli.export",
     "write a run folder (its history.h5) or a recorded dataset as a ROS 2 bag (MCAP) for "
     "Foxglove Studio, RViz and ros2 bag play"),
    ("process", "explorer.cli.process",
     "offline processing of a recorded dataset: echoes, plate estimate, grids, TUM trajectory"),
    ("simulate-dataset", "explorer.cli.simulate_dataset",
     "write a simulated format-v1 dataset (lawn-mower or exploration path) with tracker noise, "
     "odometry drift and model mismatch"),
    ("stress", "explorer.cli.stress",
     "fault-injection campaign: crashes, safety-margin violations, coverage and stop reasons "
     "per fault scenario and strategy"),
    ("live", "explorer.cli.live",
     "the live loop: explore through the adapters (simulated by default), recording a dataset"),
    ("record", "explorer.cli.record",
     "record a dataset along a lawn-mower path or CSV goals through the adapters"),
]


def version_line() -> str:
    """'ugw 0.1.0 (commit 1a2b3c4d5e6f, with local changes)' from the result provenance."""
    from ugw_slam.io.results import provenance

    p = provenance()
    commit = ("not a git checkout" if p["git_commit"] is None
              else f"commit {p['git_commit'][:12]}" + (", with local changes" if p["git_dirty"]
                                                       else ""))
    return f"ugw {p['ugw_version'] or 'unknown version'} ({commit})"


class VersionAction(argparse.Action):
    """--version: `version_line` asked only when the flag is given (it runs git)."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help=str(kwargs.get("help", "")))

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        print(version_line())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ugw",
        description="UGW-SLAM: autonomous plate exploration and mapping with ultrasonic "
                    "guided waves. Every subcommand writes result.json, config.toml and "
                    "figures into --out.",
    )
    one_line_usage_errors(parser)
    parser.add_argument("--version", action=VersionAction,
                        help="print the version and the git commit, then exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name, help_text in SUBCOMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module_name)
        module = importlib.import_module(module_name)
        module.add_arguments(p)
        add_common_arguments(p)
    return parser


#: a value that starts with "-" but is not an option: -1,0.2 or -0.5:2 or -3e-2
_NEGATIVE_VALUE = re.compile(r"^-\.?\d[\d.eE+\-]*([,:x][-+]?\.?\d[\d.eE+\-]*)*$")


def glue_negative_values(argv: list[str]) -> list[str]:
    """`--start -1,0.2` → `--start=-1,0.2`: argparse takes a token starting with "-" for an
    option unless it is a plain negative number, so a negative coordinate list would be
    refused as an unknown option."""
    out: list[str] = []
    for token in argv:
        if (out and out[-1].startswith("--") and "=" not in out[-1]
                and _NEGATIVE_VALUE.match(token)):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(glue_negative_values(sys.argv[1:] if argv is None else argv))
    module = importlib.import_module(args._module)
    return run_command(module, args)


if __name__ == "__main__":
    sys.exit(main())
