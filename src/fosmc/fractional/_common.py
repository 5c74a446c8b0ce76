"""Constants and argument checks shared by the fractional modules."""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np


_METHODS = ("full", "short", "fast")
_INITIALS = ("none", "caputo")
_WEIGHT_KINDS = ("gl", "lubich2")
_EPS = np.finfo(np.float64).eps
_isfinite = math.isfinite

#: Largest window :func:`podlubny_window` will return (2**20 samples = 17.5 min at 1 kHz).
DEFAULT_MAX_WINDOW = 2**20

def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"`{name}` must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return value


def _check_order(order) -> float:
    if isinstance(order, bool) or not isinstance(order, Real) or not 0.0 < float(order) < 2.0:
        raise ValueError(f"`order` must lie in (0, 2), got {order!r}")
    return float(order)


def _check_h(h) -> float:
    if isinstance(h, bool) or not isinstance(h, Real) or not (math.isfinite(h) and h > 0):
        raise ValueError(f"`h` must be a positive finite number, got {h!r}")
    return float(h)


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_choice(value, name: str, choices) -> str:
    if value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise ValueError(f"`{name}` must be one of {options}, got {value!r}")
    return value


def _check_tol(tol, default: float) -> float:
    if tol is None:
        return default
    if isinstance(tol, bool) or not isinstance(tol, Real) or not (0.0 < float(tol) < 1.0):
        raise ValueError(f"`tol` must lie in (0, 1), got {tol!r}")
    return float(tol)
