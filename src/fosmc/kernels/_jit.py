"""The decorator every kernel uses, and where compiled kernels are cached.

``njit(cache=True)`` writes the machine code next to the source (``__pycache__``) when that
folder is writable. For a read-only install (a system site-packages, a container image)
numba's own cache locators fall back to a per-user folder (``$XDG_CACHE_HOME/numba`` or
``~/.cache/numba``, numba's ``_UserWideCacheLocator``); ``NUMBA_CACHE_DIR`` overrides both.
``tests/test_kernels.py`` checks the fallback. Spawned workers (local process pools, Dask)
load the cached code instead of compiling per task.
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
