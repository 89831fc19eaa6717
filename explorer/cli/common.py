"""What every `ugw` subcommand shares: --config/--seed/--out/--overwrite, clean errors.

A subcommand module exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args, config, out) -> int``. `run_command` resolves the configuration (defaults, then
the TOML file, then flags the module maps in ``config_overrides(args)``), creates the output
directory (a non-empty one only with --overwrite, which empties it first, so that a folder
always holds one run), writes ``config.toml`` there *before* the work starts, and turns any
`UgwError` (and any `OSError` — a file that cannot be read or written: disk full,
permission, a directory in the way — or `MemoryError`) into one line on stderr with exit
code 1. A failed command removes the folder it created unless recorded data is in it (a
dataset with measurements, finished benchmark runs). A module with a ``--resume DIR`` flag
continues the run in DIR with DIR/config.toml.

Exit codes (README): 0 done, 1 error, 2 usage error of the flags (one line, no usage text),
3 the run ended unsafe or faulted (`explorer.engine.result.FAULT_STOPS`), 130 interrupted.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, Protocol

from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError
from ugw_slam.core.geometry import parse_plate_spec
from ugw_slam.io.results import write_json, write_result  # noqa: F401 - for the subcommands

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_FAULT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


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
                   help="output directory, empty or new (default: runs/<subcommand>-<timestamp>)")
    g.add_argument("--overwrite", action="store_true",
                   help="empty an existing --out folder of an earlier run first, and replace "
                        "an existing dataset file")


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


def exit_code(stopped_because: str) -> int:
    """The exit code of a run that ended with `stopped_because` (module docstring)."""
    from explorer.engine.result import FAULT_STOPS, STOP_INTERRUPTED

    if stopped_because == STOP_INTERRUPTED:
        return EXIT_INTERRUPTED
    return EXIT_FAULT if stopped_because in FAULT_STOPS else EXIT_OK


def output_dir(name: str, out: Path | None, overwrite: bool = False) -> tuple[Path, bool]:
    """The output folder, made empty, and whether this call created it. A non-empty folder
    is refused unless `overwrite`; then only a folder of an earlier run (it holds
    config.toml) is emptied."""
    if out is None:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{name}-{stamp}"
    if out.exists() and not out.is_dir():
        raise UgwError(f"{out}: --out is a file, not a directory")
    existing = sorted(out.iterdir()) if out.is_dir() else None
    if existing:
        if not overwrite:
            raise UgwError(f"{out}: output folder is not empty ({len(existing)} entries); "
                           "choose another --out or pass --overwrite to replace that run")
        if not (out / "config.toml").is_file():
            raise UgwError(f"{out}: not emptied by --overwrite: it holds no config.toml, so "
                           "it is not the folder of an earlier ugw run")
        for entry in existing:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UgwError(f"{out}: cannot create output directory ({exc.strerror})") from None
    return out, existing is None


def _holds_records(path: Path) -> bool:
    """False only for a dataset known to hold no measurement (created, nothing recorded);
    an unreadable file counts as holding records, so that it is kept."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            group = f.get("measurements")
            return group is not None and "signal" in group and group["signal"].shape[0] > 0
    except OSError:
        return True


def _discard(out: Path) -> None:
    """Remove a folder a failed command created, unless recorded data is in it."""
    kept = [f for f in out.glob("runs.jsonl") if f.stat().st_size > 0]
    kept += [f for f in out.glob("*.h5") if _holds_records(f)]
    if kept:
        print(f"  kept {out}: it holds recorded data ({kept[0].name})", file=sys.stderr)
        return
    shutil.rmtree(out, ignore_errors=True)


def one_line(exc: BaseException) -> str:
    """The error message on one line: 'FILE: reason' for an OSError, else str(exc)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _resumed(args: argparse.Namespace) -> tuple[Config, Path]:
    """The configuration and folder of `--resume DIR` (the run's own config.toml)."""
    out: Path = args.resume
    if args.out is not None and args.out.resolve() != out.resolve():
        raise UgwError(f"--resume {out} writes into {out}; drop --out {args.out}")
    if args.config is not None:
        raise UgwError(f"--resume {out} uses {out / 'config.toml'}; drop --config {args.config}")
    if not (out / "config.toml").is_file():
        raise UgwError(f"{out}: nothing to resume (no config.toml: not a ugw run folder)")
    return Config.from_toml(out / "config.toml"), out


def run_command(module: Any, args: argparse.Namespace) -> int:
    """Run one subcommand (module docstring); returns its exit code."""
    out, created = None, False
    try:
        if getattr(args, "resume", None) is not None:
            config, out = _resumed(args)
        else:
            config = resolve_config(args, getattr(module, "config_overrides", None))
            out, created = output_dir(module.NAME, args.out, args.overwrite)
            config.write(out / "config.toml")
        return int(module.run(args, config, out))
    except (UgwError, OSError) as exc:
        print(f"ugw {module.NAME}: error: {one_line(exc)}", file=sys.stderr)
    except MemoryError:
        print(f"ugw {module.NAME}: error: out of memory (an input asks for too much data)",
              file=sys.stderr)
    except KeyboardInterrupt:
        print(f"\nugw {module.NAME}: interrupted; kept what was done in {out}"
              if out is not None else f"\nugw {module.NAME}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if created and out is not None:
        _discard(out)
    return EXIT_ERROR
