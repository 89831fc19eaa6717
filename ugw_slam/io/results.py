"""Result files: JSON with numpy values converted and NaN/inf written as null."""

from __future__ import annotations

import json
import math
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
