"""How much memory a run or a study will hold, checked before anything is allocated.

A simulation records every requested series at every kept sample: ``(n_t, B, width)``
float64 arrays, so its memory is

    bytes ≈ (N / every + 1) × B × Σ widths × 8

with N control periods, B runs in the batch and the widths of the recorded series (``x``:
5, ``tau_d``: 3, ``x_d`` and ``weight_norm``: 1, every other standard series 2); ``x`` is
recorded whenever a series derived from the state (``chi``, ``error``, ...) is asked for.
A controller whose state grows with the run says by how much (``Controller.state_bytes``:
the full-memory Grünwald–Letnikov derivative's history, (N + 1) × B × 2 × 8 bytes).
A study additionally holds its plan, about :data:`PLAN_BYTES_PER_RUN` per run (each run's
validated scenario), and ``workers`` chunks at a time, each in a worker process of about
:data:`WORKER_BYTES`.

:func:`check` refuses (:class:`MemoryRefused`) what would not fit in the memory available
now (``MemAvailable`` of ``/proc/meminfo``, or the cgroup's limit if lower), with the
figure and how to reduce it. Where the available memory cannot be read nothing is refused.
"""

from __future__ import annotations

import math
import os
from typing import Sequence

__all__ = ["MemoryRefused", "PLAN_BYTES_PER_RUN", "WORKER_BYTES", "available_bytes", "check", "check_simulation", "check_study",
           "recorded_width", "simulation_bytes", "study_bytes"]

#: Memory of one planned run (its validated Scenario and table columns), measured with
#: tracemalloc on the paper scenario: about 17 kB, peak 27 kB while planning.
PLAN_BYTES_PER_RUN = 20_000
#: Memory of one worker process before it simulates anything (Python, numpy, scipy, pandas,
#: fosmc imported): about 117 MB peak RSS, measured with ``resource.getrusage``.
WORKER_BYTES = 120_000_000
#: Widths of the series the recorder knows; any other (a controller diagnostic) counts as 2.
WIDTHS = {"x": 5, "tau_d": 3, "x_d": 1, "weight_norm": 1, "pose_d": 3, "pose_error": 3, "position_error": 1,
          "cross_track": 1}
_NEEDS_STATE = {"x", "chi", "chi_dot", "error", "error_rate"}


class MemoryRefused(ValueError):
    """A run or study that would not fit in the available memory (refused before allocating)."""


def available_bytes() -> int | None:
    """Memory available to this process now, in bytes (None if it cannot be read)."""
    found = []
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        if limit.isdigit():
            with open("/sys/fs/cgroup/memory.current", encoding="ascii") as fh:
                found.append(max(0, int(limit) - int(fh.read().strip())))
    except (OSError, ValueError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
            return None
    return min(found)


def recorded_width(names: Sequence[str]) -> int:
    """Σ widths of the recorded series ``names`` (plus ``x`` when a state series needs it)."""
    names = set(names)
    if names & _NEEDS_STATE:
        names.add("x")
    return sum(WIDTHS.get(name, 2) for name in names)


def simulation_bytes(n_steps: int, runs: int, names: Sequence[str], every: int = 1, state_bytes: int = 0) -> int:
    """Bytes a simulation of ``runs`` runs and ``n_steps`` control periods records (module
    docstring), plus ``state_bytes`` the controller's state grows to (its ``state_bytes``)."""
    samples = n_steps // max(1, int(every)) + 1
    return int(samples * runs * recorded_width(names) * 8 + state_bytes)


def _size(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def check(n_bytes: float, what: str, reduce: str, available: int | None = None) -> None:
    """Raise :class:`MemoryRefused` if ``n_bytes`` exceed the available memory.

    ``what`` says what needs the memory, ``reduce`` how to need less; both go into the message.
    """
    available = available_bytes() if available is None else available
    if available is None or not math.isfinite(n_bytes):
        if math.isfinite(n_bytes):
            return
    elif n_bytes <= available:
        return
    have = "unknown" if available is None else _size(available)
    raise MemoryRefused(f"{what} would need about {_size(n_bytes)} of memory, more than the {have} available; "
                        f"refused before allocating. To reduce it: {reduce}")


def check_simulation(problem, controller, names: Sequence[str], every: int = 1) -> None:
    """The check at the top of :func:`fosmc.simulation.simulate`, before it allocates: the
    recorded series and what the controller says its state grows to (``state_bytes``)."""
    grows = getattr(controller, "state_bytes", None)
    state = int(grows(problem.n_steps + 1, problem.batch_size)) if callable(grows) else 0
    need = simulation_bytes(problem.n_steps, problem.batch_size, names, every, state_bytes=state)
    check(need, f"simulating {problem.batch_size} run(s) × {problem.n_steps + 1} samples, recording "
                f"{', '.join(names)}",
          "record fewer series (`record=`), keep every k-th sample (`every=`), simulate fewer runs per call "
          "(a smaller --chunk-size) or a shorter `time.final`")


def study_bytes(n_runs: int, n_steps: int, record: Sequence[str], chunk_size: int | None = None,
                workers: int = 1) -> tuple[int, int]:
    """(plan bytes, bytes of ``workers`` chunks of ``chunk_size`` runs in flight and their processes) of a study."""
    plan = n_runs * PLAN_BYTES_PER_RUN
    if chunk_size is None:
        return plan, 0
    in_flight = min(workers, max(1, math.ceil(n_runs / chunk_size)))
    extra = in_flight * WORKER_BYTES if workers > 1 else 0  # worker processes (the serial executor has none)
    return plan, in_flight * simulation_bytes(n_steps, min(chunk_size, n_runs), record) + extra


def check_study(n_runs: int, n_steps: int, record: Sequence[str], chunk_size: int | None = None,
                workers: int = 1) -> None:
    """Refuse a study whose plan (and chunks in flight) would not fit; cheap: nothing is planned yet."""
    plan, chunks = study_bytes(n_runs, n_steps, record, chunk_size, workers)
    if chunk_size is None:
        check(plan, f"planning {n_runs} runs (about {PLAN_BYTES_PER_RUN // 1000} kB each)",
              "fewer runs (--runs) or fewer grid points per study; split a large study into several")
    else:
        in_flight = min(workers, max(1, math.ceil(n_runs / chunk_size)))
        check(plan + chunks, f"{n_runs} planned runs ({_size(plan)}) and {in_flight} chunk(s) of {chunk_size} runs × "
                             f"{n_steps + 1} samples in flight ({_size(chunks)}"
                             + (f", with {in_flight} worker processes" if workers > 1 else "") + ")",
              "fewer runs per chunk (--chunk-size), fewer --workers, fewer runs, or a shorter `time.final`")
