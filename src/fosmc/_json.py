"""JSON helpers shared by the reports (no fosmc imports)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["json_float", "jsonable"]


def json_float(x):
    """JSON has no NaN or Infinity: encode them as the strings "NaN", "inf", "-inf"."""
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def jsonable(obj):
    """``obj`` with numpy scalars as Python numbers and non-finite floats as strings (:func:`json_float`)."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return json_float(obj)
    return obj
