"""Executors: where the chunks of a study run — in process, in local processes, or on Dask.

**Contract.** An :class:`Executor` is a context manager; inside ``with executor:`` call
``executor.map_unordered(fn, items, keys)``, which applies the picklable, top-level function
``fn`` to every item and yields ``(index, fn(items[index]))`` *as each one finishes*, in
completion order. It guarantees:

* every index is yielded at most once (a chunk Dask retries after losing a worker is still
  one result);
* an exception raised by ``fn`` is re-raised by the iterator, and the remaining work is
  cancelled;
* closing the iterator early (``break``, an exception in the consumer, Ctrl-C) cancels
  what has not started; leaving the ``with`` block releases every worker. After a
  ``KeyboardInterrupt`` nothing in flight is waited for: the worker processes the executor
  started (the local pool's, a LocalCluster's) are stopped at once. On a remote Dask
  cluster the unfinished tasks are cancelled; one already running cannot be stopped by
  Dask, so its worker finishes it and discards the result.

Results must not depend on the executor: ``fn`` must be a pure function of its item. The
study code (:mod:`fosmc.experiments.engine.study`) relies on this for bit-for-bit invariance.

**Registry** (:data:`EXECUTORS`, :func:`make_executor`):

``serial``
    In this process, one item after another. Nothing to start; for tests and debugging
    (breakpoints and tracebacks work).
``local``
    A :class:`concurrent.futures.ProcessPoolExecutor` with ``workers`` processes (default:
    the CPUs this process may use). Processes are *spawned*, not forked: forking a process
    that already runs threads (Dask's, BLAS's) can deadlock, and spawned workers start with
    a clean state.
``threads``
    A :class:`concurrent.futures.ThreadPoolExecutor` with ``workers`` threads in this
    process (default: the CPUs this process may use). Nothing to start (no process to spawn,
    nothing to import or unpickle), so it wins for studies of seconds to minutes on a few
    cores; the compiled closed loop and the metrics release the GIL (``nogil`` kernels), the
    Python around them does not, so it scales less far than processes on many cores. A
    chunk already running when the study is interrupted cannot be stopped: the process
    exits once it finishes (seconds). ``fn`` must be thread-safe (the study's is: it shares
    nothing between chunks).
``dask``
    A :class:`distributed.Client` connected to ``scheduler`` (``tcp://HOST:PORT``), or to a
    :class:`distributed.LocalCluster` of ``workers`` single-threaded worker processes on
    loopback (``processes=True, threads_per_worker=1``, no dashboard) started and stopped
    by the executor. Tasks carry deterministic keys (the chunk ids) and ``retries`` (default
    1) so that a worker lost mid-chunk costs a recomputation, never a duplicate. Workers on
    a remote cluster must have the same ``fosmc`` installed; this is checked on connect.

**Threads.** Each worker is one process running single-threaded BLAS
(``OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=1``): the simulation's small
matrices gain nothing from BLAS threads, and on a 2-core machine two processes each
running multi-threaded OpenBLAS stall. The variables are set in the environment the local
workers are started with (the driver's own environment is restored on exit); a remote Dask
cluster's workers are configured by whoever starts them.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import threading
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, Iterator, Sequence

__all__ = ["EXECUTORS", "DaskExecutor", "Executor", "ExecutorError", "LocalExecutor", "SerialExecutor",
           "ThreadExecutor", "default_workers", "make_executor", "worker_environment"]

#: Environment of every local worker process (see the module docstring).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class ExecutorError(RuntimeError):
    """An executor cannot start: no scheduler at the address, workers without fosmc, ..."""


def default_workers() -> int:
    """The number of CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _check_workers(workers: int | None) -> int:
    if workers is None:
        return default_workers()
    if int(workers) != workers or workers < 1:
        raise ValueError(f"`workers` must be an integer >= 1, got {workers!r}")
    return int(workers)


class Executor(ABC):
    """Runs ``fn`` over items and yields results as they finish (see the module docstring)."""

    name: ClassVar[str] = ""

    def __enter__(self) -> "Executor":
        self.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(interrupted=exc_type is not None and issubclass(exc_type, KeyboardInterrupt))

    def start(self) -> None:
        """Acquire the workers (called by ``__enter__``)."""

    def close(self, interrupted: bool = False) -> None:
        """Release the workers (called by ``__exit__``); stop them at once if ``interrupted``."""

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many items can run at the same time (a hint for chunk sizes)."""

    @abstractmethod
    def map_unordered(
        self, fn: Callable[[Any], Any], items: Sequence[Any], keys: Sequence[str] | None = None
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(items[index]))`` for every item, in completion order.

        ``keys`` (unique strings, one per item) name the tasks where the executor can use
        names (Dask); default ``item-<index>``.
        """

    def describe(self) -> dict:
        """JSON-compatible description (for logs and benchmarks)."""
        return {"name": self.name, "workers": self.workers}


class SerialExecutor(Executor):
    """Everything in this process, in order."""

    name = "serial"

    @property
    def workers(self) -> int:
        return 1

    def map_unordered(self, fn, items, keys=None):
        for index, item in enumerate(items):
            yield index, fn(item)


class _Environment:
    """Set variables now, restore them on :meth:`restore`."""

    def __init__(self, values: dict[str, str]):
        self._saved = {k: os.environ.get(k) for k in values}
        os.environ.update(values)

    def restore(self) -> None:
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def worker_environment() -> Iterator[None]:
    """:data:`WORKER_ENV` in this process's environment (processes started inside inherit it), restored on exit."""
    env = _Environment(WORKER_ENV)
    try:
        yield
    finally:
        env.restore()


class LocalExecutor(Executor):
    """A pool of ``workers`` spawned processes on this machine."""

    name = "local"

    def __init__(self, workers: int | None = None, start_method: str = "spawn"):
        self._workers = _check_workers(workers)
        if start_method not in multiprocessing.get_all_start_methods():
            raise ValueError(f"`start_method` must be one of {', '.join(multiprocessing.get_all_start_methods())}, "
                             f"got {start_method!r}")
        self._start_method = start_method
        self._pool = None
        self._env: _Environment | None = None

    @property
    def workers(self) -> int:
        return self._workers

    def start(self) -> None:
        from concurrent.futures import ProcessPoolExecutor

        # Workers are spawned on demand while tasks are submitted; they inherit this
        # environment, which is restored when the executor closes.
        self._env = _Environment(WORKER_ENV)
        self._pool = ProcessPoolExecutor(max_workers=self._workers,
                                         mp_context=multiprocessing.get_context(self._start_method),
                                         initializer=worker_start, initargs=(os.getpid(),))

    def close(self, interrupted: bool = False) -> None:
        pool, self._pool = self._pool, None
        try:
            if pool is not None:
                with _cancelled_race_quiet():
                    if interrupted:
                        # Do not wait for chunks in flight: their results would be discarded anyway.
                        for process in list(getattr(pool, "_processes", {}).values()):
                            process.terminate()
                    pool.shutdown(wait=True, cancel_futures=True)
        finally:
            if self._env is not None:
                self._env.restore()
                self._env = None

    def map_unordered(self, fn, items, keys=None):
        if self._pool is None:
            raise RuntimeError("use the executor inside `with executor:`")
        with _sigint_blocked():  # the workers spawned by these submits start with it blocked (see worker_start)
            futures = {self._pool.submit(fn, item): index for index, item in enumerate(items)}
        return _yield_completed(futures)


@contextlib.contextmanager
def _sigint_blocked():
    """Hold off Ctrl-C (and SIGTERM) while worker processes are spawned: they start with SIGINT blocked.

    Blocking SIGINT in this thread keeps it from the children it spawns, but a Ctrl-C to the
    process group may still reach another thread, and Python then raises ``KeyboardInterrupt``
    in the main thread at once — possibly between a child's start and the write of its start-up
    data, which the child then reports as a traceback (``EOFError``). So in the main thread the
    handlers only note the signal meanwhile; it is raised as ``KeyboardInterrupt`` when the
    spawning is done. Nothing is lost.
    """
    import signal

    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    caught: list[int] = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            if callable(signal.getsignal(number)):  # a Python handler; SIG_IGN, SIG_DFL or a C one is left alone
                handlers[number] = signal.signal(number, lambda signum, frame: caught.append(signum))
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        for number, handler in handlers.items():
            signal.signal(number, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)  # a SIGINT still pending goes to the usual handler
    if caught:
        raise KeyboardInterrupt


def worker_start(parent: int) -> None:
    """Initializer of every local worker: Ctrl-C is the driver's to handle; exit when the driver is gone.

    Ctrl-C in a terminal reaches every process of the group. A worker ignores it, so it prints
    no traceback; the driver stops the workers itself (:meth:`LocalExecutor.close`). The worker
    starts with SIGINT blocked (:func:`_sigint_blocked`), so not even its start-up imports see
    one; here it is ignored, then unblocked (a pending one is dropped). A driver killed outright
    (``kill -9``) cannot stop its workers: a daemon thread sees the parent change
    (``os.getppid()``: the orphan is adopted by another process) and ends the worker within a second.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    threading.Thread(target=_watch_parent, args=(parent,), name="fosmc-parent-watch", daemon=True).start()


def _watch_parent(parent: int, every: float = 0.5) -> None:
    import time

    while os.getppid() == parent:
        time.sleep(every)
    os._exit(1)  # nobody is left to read this worker's results


@contextlib.contextmanager
def _cancelled_race_quiet():
    """Silence CPython's gh-107219 race while a process pool is shut down after an interrupt.

    Once its workers are terminated, the pool's manager thread may set an exception on a future
    already cancelled and print the ``InvalidStateError`` traceback (CPython ignores it from 3.12
    on). Nothing is lost: the future was cancelled on purpose. Any other thread error still prints.
    """
    from concurrent.futures import InvalidStateError

    previous = threading.excepthook

    def hook(args):
        if not issubclass(args.exc_type, InvalidStateError):
            previous(args)

    threading.excepthook = hook
    try:
        yield
    finally:
        threading.excepthook = previous


def _map_on_pool(pool, fn, items):
    """(index, fn(item)) as each finishes on a concurrent.futures pool; the rest cancelled on exit."""
    if pool is None:
        raise RuntimeError("use the executor inside `with executor:`")
    yield from _yield_completed({pool.submit(fn, item): index for index, item in enumerate(items)})


#: How often a consumer waiting on a pool looks for futures cancelled behind its back, s.
_CANCEL_POLL_S = 0.25


def _yield_completed(futures):
    """(index, result) of each future as it finishes; the rest cancelled when the consumer stops.

    Not ``as_completed`` alone: ``ProcessPoolExecutor.shutdown(cancel_futures=True)`` (what
    :meth:`LocalExecutor.close` does after Ctrl-C) cancels the pending futures without waking
    the threads waiting on them, so a thread of another study sharing the pool waited forever
    and the interpreter hung at exit. Waiting in short rounds, a cancelled future ends the
    consumer with :class:`concurrent.futures.CancelledError`.
    """
    from concurrent.futures import CancelledError, as_completed
    from concurrent.futures import TimeoutError as NotYet

    pending = set(futures)
    try:
        rounds = as_completed(pending, timeout=_CANCEL_POLL_S)
        while pending:
            try:
                future = next(rounds)
            except NotYet:  # nothing finished this round: cancelled behind our back, or just slow
                if any(f.cancelled() for f in pending):
                    raise CancelledError("the pool was shut down (interrupted) while these tasks waited") from None
                rounds = as_completed(pending, timeout=_CANCEL_POLL_S)  # one waiter per future per round
                continue
            pending.discard(future)
            yield futures[future], future.result()  # outside the try: a task's own TimeoutError propagates
    finally:
        for future in futures:
            future.cancel()


class ThreadExecutor(Executor):
    """A pool of ``workers`` threads in this process (see the module docstring)."""

    name = "threads"

    def __init__(self, workers: int | None = None):
        self._workers = _check_workers(workers)
        self._pool = None

    @property
    def workers(self) -> int:
        return self._workers

    def start(self) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=self._workers, thread_name_prefix="fosmc")

    def close(self, interrupted: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            # A running chunk cannot be stopped; after an interrupt it is not waited for here.
            pool.shutdown(wait=not interrupted, cancel_futures=True)

    def map_unordered(self, fn, items, keys=None):
        return _map_on_pool(self._pool, fn, items)


#: Seconds a LocalCluster worker gets to stop when the study is interrupted (then it is killed).
_INTERRUPT_TIMEOUT = 0.5


async def _stop_nannies(nannies: list, timeout: float) -> None:
    """Close the nannies of a LocalCluster at once: each kills its worker after ``0.8 timeout`` s."""
    import asyncio

    from distributed import Nanny

    await asyncio.gather(*(n.close(timeout=timeout, reason="fosmc-interrupted") for n in nannies
                           if isinstance(n, Nanny)), return_exceptions=True)


def _worker_probe() -> str:
    import fosmc

    return fosmc.__version__


class DaskExecutor(Executor):
    """Chunks as tasks of a Dask distributed cluster (remote, or a LocalCluster we start)."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None, retries: int = 1,
                 timeout: float = 30.0):
        if scheduler is not None and workers is not None:
            raise ValueError("give either `scheduler` (an existing cluster) or `workers` (a LocalCluster), not both")
        if scheduler is not None and not (isinstance(scheduler, str) and "://" in scheduler):
            raise ValueError(f"`scheduler` must be an address such as tcp://HOST:PORT, got {scheduler!r}")
        self._scheduler = scheduler
        self._n = None if scheduler is not None else _check_workers(workers)
        if int(retries) != retries or retries < 0:
            raise ValueError(f"`retries` must be an integer >= 0, got {retries!r}")
        self._retries = int(retries)
        self._timeout = float(timeout)
        self._client = None
        self._cluster = None
        self._futures: list = []

    @property
    def workers(self) -> int:
        if self._client is None:
            return self._n or 1
        info = self._client.scheduler_info()
        return max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def start(self) -> None:
        from distributed import Client, LocalCluster

        if self._scheduler is None:
            self._cluster = LocalCluster(
                n_workers=self._n, threads_per_worker=1, processes=True, dashboard_address=None,
                host="127.0.0.1", silence_logs=logging.ERROR, env=dict(WORKER_ENV),
            )
            try:
                self._client = Client(self._cluster, timeout=self._timeout)
            except BaseException:
                self.close()
                raise
            return
        try:
            self._client = Client(self._scheduler, timeout=self._timeout)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {self._scheduler}: {exc}") from None
        try:
            versions = self._client.run(_worker_probe)
        except Exception as exc:  # a worker that cannot import fosmc fails to unpickle the probe
            self.close()
            raise ExecutorError(f"the Dask workers at {self._scheduler} cannot run fosmc "
                                f"({type(exc).__name__}: {exc}); install the same fosmc on every worker") from None
        import fosmc

        wrong = {w: v for w, v in versions.items() if v != fosmc.__version__}
        if not versions:
            self.close()
            raise ExecutorError(f"the Dask scheduler at {self._scheduler} has no workers")
        if wrong:
            self.close()
            raise ExecutorError(f"Dask workers run another fosmc version than this one ({fosmc.__version__}): {wrong}")

    def close(self, interrupted: bool = False) -> None:
        """Release the client and the LocalCluster we started.

        When ``interrupted``: cancel every task not yet finished, then stop the LocalCluster's
        worker processes at once (a graceful close waits about 4 s for a chunk in flight
        before the nannies kill their workers). Dask cannot stop a task already running on a
        remote cluster: it is cancelled, the worker finishes it and discards the result, and
        the client closes without waiting for it.
        """
        client, cluster = self._client, self._cluster
        futures, self._futures = self._futures, []
        self._client = self._cluster = None
        try:
            if client is not None:
                if interrupted:
                    pending = [f for f in futures if not f.done()]
                    if pending:
                        with contextlib.suppress(Exception):  # best effort: we are leaving anyway
                            client.cancel(pending, force=True)
                    if cluster is not None:
                        with contextlib.suppress(Exception):
                            cluster.sync(_stop_nannies, list(cluster.workers.values()), _INTERRUPT_TIMEOUT)
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def map_unordered(self, fn, items, keys=None):
        from distributed import as_completed

        if self._client is None:
            raise RuntimeError("use the executor inside `with executor:`")
        keys = list(keys) if keys is not None else [f"item-{i}" for i in range(len(items))]
        if len(set(keys)) != len(keys) or len(keys) != len(items):
            raise ValueError("`keys` must hold one unique key per item")
        futures = [self._client.submit(fn, item, key=f"fosmc-{key}", pure=False, retries=self._retries)
                   for item, key in zip(items, keys)]
        self._futures = [f for f in self._futures if not f.done()] + futures
        index = {f.key: i for i, f in enumerate(futures)}
        seen: set[int] = set()
        try:
            for future in as_completed(futures):
                i = index[future.key]
                if i in seen:  # pragma: no cover - as_completed yields each future once
                    continue
                seen.add(i)
                value = future.result()
                future.release()  # the driver has the result; let the cluster forget it
                yield i, value
        finally:
            pending = [f for f in futures if not f.done()]
            if pending and self._client is not None:
                self._client.cancel(pending)

    def describe(self) -> dict:
        out = super().describe()
        out["scheduler"] = self._scheduler or "LocalCluster"
        return out


#: Executor classes by name.
EXECUTORS: dict[str, type[Executor]] = {"serial": SerialExecutor, "local": LocalExecutor, "threads": ThreadExecutor,
                                        "dask": DaskExecutor}


def make_executor(name: str = "local", *, workers: int | None = None, scheduler: str | None = None,
                  **options) -> Executor:
    """An executor by registry name.

    ``serial`` takes no options; ``local`` and ``threads`` take ``workers``; ``dask`` takes ``scheduler``
    *or* ``workers`` (LocalCluster size) and ``retries``.
    """
    if name not in EXECUTORS:
        raise ValueError(f"`executor` must be one of {', '.join(EXECUTORS)}, got {name!r}")
    if name == "serial":
        if scheduler is not None:
            raise ValueError("`scheduler` needs the dask executor")
        return SerialExecutor()
    if name == "local":
        if scheduler is not None:
            raise ValueError("`scheduler` needs the dask executor")
        return LocalExecutor(workers=workers, **options)
    if name == "threads":
        if scheduler is not None:
            raise ValueError("`scheduler` needs the dask executor")
        return ThreadExecutor(workers=workers, **options)
    return DaskExecutor(scheduler=scheduler, workers=workers, **options)
