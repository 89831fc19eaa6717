"""Result files: JSON with numpy values converted and NaN/inf written as null, and the
provenance (package version, git commit) every result.json carries (docs/result-format.md)."""

from __future__ import annotations

import functools
import json
import math
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np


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
