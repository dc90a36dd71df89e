"""JSON helpers: strict JSON has no inf/NaN and no numpy scalars."""

from __future__ import annotations

import json
import math

import numpy as np

from .files import atomic_write_text


def json_safe(obj):
    """A copy of ``obj`` with numpy scalars/arrays as Python values and inf/NaN as None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def write_json(path, obj) -> None:
    """Strict JSON, written atomically."""
    atomic_write_text(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def as_float(value) -> float:
    """A JSON or TOML number as a float: NaN for anything else (a bool, a string, a list) and for an
    integer beyond any float, which ``float()`` refuses with an ``OverflowError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    try:
        return float(value)
    except OverflowError:
        return math.nan
