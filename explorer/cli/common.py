"""What every `ugw` subcommand shares: --config/--seed/--out, result files, clean errors.

A subcommand module exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args, config, out) -> int``. `run_command` resolves the configuration (defaults, then
the TOML file, then flags the module maps in ``config_overrides(args)``), creates the output
directory, writes ``config.toml`` there *before* the work starts, and turns any `UgwError`
(and any `OSError` — a file that cannot be read or written: disk full, permission, a
directory in the way — or `MemoryError`) into one line on stderr with exit code 1. A usage
error of a subcommand's flags is one line on stderr with exit code 2 (argparse's
convention), without the usage text.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, Protocol

from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError
from ugw_slam.core.geometry import parse_plate_spec
from ugw_slam.io.results import write_json  # noqa: F401 - re-exported for the subcommands


class Subcommand(Protocol):
    NAME: str
    HELP: str

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace, config: Config, out: Path) -> int: ...


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """--config, --seed and --out; usage errors of this parser become one line (exit 2)."""
    one_line_usage_errors(parser)
    g = parser.add_argument_group("common options")
    g.add_argument("--config", metavar="FILE.toml", type=Path,
                   help="configuration file; keys not given keep the Table 3.1 defaults")
    g.add_argument("--seed", type=int, default=None,
                   help="random seed (default: the config's seed, 0)")
    g.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output directory (default: runs/<subcommand>-<timestamp>)")


def one_line_usage_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make `parser.error` print one line, pointing at --help, and exit with 2 (no usage)."""
    def error(message: str) -> NoReturn:
        parser.exit(2, f"{parser.prog}: error: {message} (see {parser.prog} --help)\n")
    parser.error = error  # type: ignore[method-assign]
    return parser


def plate_overrides(spec: str | tuple[float, float, float, float, float]) -> dict[str, Any]:
    """Dotted config overrides for a plate 'WxH[:angle_deg[:x0,y0]]' (or its parsed tuple)."""
    w, h, angle, x0, y0 = parse_plate_spec(spec) if isinstance(spec, str) else spec
    return {"plate.width": w, "plate.height": h, "plate.angle_deg": angle,
            "plate.x0": x0, "plate.y0": y0}


def resolve_config(args: argparse.Namespace,
                   overrides: Callable[[argparse.Namespace], dict[str, Any]] | None) -> Config:
    config = Config.from_toml(args.config) if args.config is not None else Config()
    changes: dict[str, Any] = dict(overrides(args)) if overrides is not None else {}
    if args.seed is not None:
        changes["seed"] = args.seed
    return config.replace(**changes) if changes else config


def output_dir(name: str, out: Path | None) -> Path:
    if out is None:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{name}-{stamp}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UgwError(f"{out}: cannot create output directory ({exc.strerror})") from None
    return out


def one_line(exc: BaseException) -> str:
    """The error message on one line: 'FILE: reason' for an OSError, else str(exc)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def run_command(module: Any, args: argparse.Namespace) -> int:
    try:
        config = resolve_config(args, getattr(module, "config_overrides", None))
        out = output_dir(module.NAME, args.out)
        config.write(out / "config.toml")
        return int(module.run(args, config, out))
    except UgwError as exc:
        print(f"ugw {module.NAME}: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"ugw {module.NAME}: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"ugw {module.NAME}: error: out of memory (an input asks for too much data)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"ugw {module.NAME}: interrupted", file=sys.stderr)
        return 130
