"""Result files: JSON with numpy values converted and NaN/inf written as null, and the
provenance (package version, git commit) every result.json carries (docs/result-format.md);
`read_json` reads one back with errors that name the file."""

from __future__ import annotations

import functools
import json
import math
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ugw_slam.core.errors import ResultError


def _jsonable(obj: Any) -> Any:
    """`obj` with numpy arrays and scalars as Python values, tuples as lists, NaN/inf None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON with numpy values converted and NaN/inf as null."""
    path.write_text(json.dumps(_jsonable(data), indent=1) + "\n", encoding="utf-8")


def read_json(path: str | Path, kind: str = "result file") -> dict[str, Any]:
    """The JSON object in the file at `path`; a missing, unreadable or non-UTF-8 file, bad
    JSON or a value other than an object raises a one-line ResultError naming the file."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a directory, or a FIFO that would block
        raise ResultError(f"{path}: cannot read {kind} (not a regular file)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ResultError(f"{path}: cannot read {kind} ({reason})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path}: not a JSON {kind} ({exc})") from None
    if not isinstance(data, dict):
        raise ResultError(f"{path}: a {kind} holds a JSON object, got {type(data).__name__}")
    return data


@functools.cache
def provenance() -> dict[str, Any]:
    """{"ugw_version": the installed package version, "git_commit": HEAD of the checkout the
    package runs from (None outside a git checkout), "git_dirty": uncommitted changes}."""
    try:
        version = metadata.version("ugw-slam")
    except metadata.PackageNotFoundError:
        version = None
    root = Path(__file__).resolve().parents[2]
    commit, dirty = None, None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=5)
        commit = head.stdout.strip() or None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no"], check=True, capture_output=True,
                                text=True, timeout=5)
        dirty = bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return {"ugw_version": version, "git_commit": commit, "git_dirty": dirty}


def write_result(path: Path, data: dict[str, Any]) -> None:
    """result.json: `data` after the provenance keys (`provenance`)."""
    write_json(path, {**provenance(), **data})
