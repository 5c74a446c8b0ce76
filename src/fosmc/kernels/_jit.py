"""The decorator every kernel uses.

``cache=True`` writes the machine code to :data:`fosmc.kernels.CACHE_DIR` (a per-user folder
named after a hash of the kernel sources; see :mod:`fosmc.kernels`).
"""

from __future__ import annotations

import numba

__all__ = ["njit", "SWITCH_KINDS"]


def njit(*args, **kwargs):
    """``numba.njit`` with ``cache=True``, ``nogil=True`` and IEEE division (``error_model="numpy"``); never fastmath."""
    kwargs.setdefault("cache", True)
    kwargs.setdefault("nogil", True)
    kwargs.setdefault("error_model", "numpy")  # IEEE division (x/0 = inf), no Python exception checks
    return numba.njit(*args, **kwargs)


#: Switching functions of the sliding-mode laws, by kernel code.
SWITCH_KINDS = {"sign": 0, "sat": 1, "tanh": 2}
