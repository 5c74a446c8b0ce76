"""BLAS pinned to one thread where results must not depend on the process's thread count.

LAPACK and multi-threaded BLAS split their sums by thread, so the last bits of an
eigendecomposition or a large product change with the thread count. Worker processes run
with one BLAS thread (:data:`fosmc.experiments.engine.executors.WORKER_ENV`); wherever fosmc builds
numbers that feed a simulation with LAPACK, it pins the calling process to one thread for the
duration, so a run in the main process equals the same run in a worker bit for bit.
``threadpoolctl`` is the dependency for this: it finds the BLAS libraries numpy and scipy
loaded (OpenBLAS, MKL, BLIS) and sets their thread counts through their own APIs.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

__all__ = ["BlasPin", "one_blas_thread"]


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS library limited to one thread (restored after)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


class BlasPin:
    """:func:`one_blas_thread` for a hot loop: the BLAS libraries are found once, when it is made.

    ``with pin:`` then costs microseconds where :func:`one_blas_thread` costs a millisecond (it
    reads the process's memory map each time to find the libraries). Make it after the
    libraries the block uses are loaded (a library loaded later is not pinned).
    """

    def __init__(self) -> None:
        from threadpoolctl import ThreadpoolController

        self._controller = ThreadpoolController()
        self._active: list = []

    def __enter__(self) -> "BlasPin":
        limiter = self._controller.limit(limits=1, user_api="blas")
        limiter.__enter__()
        self._active.append(limiter)
        return self

    def __exit__(self, *exc) -> None:
        self._active.pop().__exit__(*exc)
