"""Studies: many runs of a scenario — a Monte Carlo, a sweep, or both — chunked, executed, stored.

A :class:`Study` is a base scenario, the controllers to compare, an optional parameter grid
(:mod:`fosmc.experiments.engine.sweep`) and a number of Monte Carlo draws per grid point
(:mod:`fosmc.experiments.engine.montecarlo`). :func:`run_study` turns it into runs, groups them into
chunks, has an executor (:mod:`fosmc.experiments.engine.executors`) simulate the chunks, and writes
each finished chunk to the results folder (:mod:`fosmc.experiments.engine.store`) as it arrives.

**Runs.** Grid point ``p`` (``p = 0`` when there is no grid) and run ``r`` make run
``(p, r)``; each controller simulates every run. With ``runs = 0`` (a plain sweep) there is
one run per point: the point's scenario as written, its own seed. With ``runs = N >= 1``
the runs are Monte Carlo draws ``r = 0 … N−1`` from the point's ``[uncertainty]`` and the
master ``seed``; draw ``r`` is the same at every grid point (common random numbers: a
difference between two grid points is not blurred by different draws).

**Chunks.** The (run, controller) tasks are grouped by controller and
:func:`fosmc.problem.batch_key` (structurally equal runs), ordered by (point, run), and split
into chunks of ``chunk_size`` runs. A chunk is one call
``simulate(scenarios, controller, record=("error", "tau"))`` — ``error_rate`` too with
``save_series`` — followed by :func:`fosmc.metrics.summary` of the batch (a run's metrics do not depend on
its batch: each is one pass over that run's samples in time order). If the batch cannot be built
because of one run (``ValueError`` from the problem or the controller: its initial state lies
in the chart's singular band, say), or RK45 fails on one run
(:class:`fosmc.integrators.IntegrationError`), its runs are simulated one by one and each run
that raises is recorded with ``success = False`` and the reason: a run is never dropped, and
one bad run does not abort the study. Any other exception is a bug, not a property of a run:
the chunk fails with :class:`ChunkError` naming it, the study stops (the finished chunks
stay saved), and nothing is retried behind the user's back. Messages name the study's run
(``run 8``, ``run 2 of grid point 3``), never the index inside the chunk's batch.

**Memory.** :func:`plan_study` refuses a study whose plan would not fit in memory before it
plans anything (``--runs 1000000000`` is refused at once, not planned for hours), and
:func:`run_study` refuses chunks that would not fit (:mod:`fosmc.memory`).

**Invariance.** A run's scenario depends only on (base, grid point, master seed, run index);
its simulation only on its scenario (``simulate`` is bitwise batch-invariant); its metrics
only on its series. So the assembled table — and the bytes of ``runs.csv`` — are identical
whatever the executor, the number of workers or the chunk size, and a resumed study equals
an uninterrupted one. ``tests/test_montecarlo.py``, ``tests/test_sweep.py`` and
``tests/test_executors.py`` check this exactly.

**Interrupts.** Ctrl-C (or any exception) stops submitting work and releases the workers; the
folder keeps only whole chunk files, and :class:`StudyInterrupted` says how many runs are
saved. Running the same study again into the same folder resumes it.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from fosmc._version import __version__
from fosmc.config import Scenario, ScenarioError, apply_overrides
from fosmc.experiments.engine.executors import Executor, LocalExecutor
from fosmc.experiments.engine.montecarlo import replaced_paths, run_scenario
from fosmc.experiments.engine.sweep import GridAxis, grid_points, grid_scenarios

if TYPE_CHECKING:  # pandas (and the store, which needs it) only where tables are made: a worker
    # that runs chunks never imports it, so it starts about a second sooner.
    import pandas as pd

    from fosmc.experiments.engine.store import StudyStore

__all__ = [
    "RECORD",
    "SERIES_RECORD",
    "POSE_RECORD",
    "POSE_SERIES_RECORD",
    "ChunkError",
    "ChunkJob",
    "ChunkOutput",
    "Plan",
    "Study",
    "StudyInterrupted",
    "StudyResult",
    "assemble",
    "auto_chunk_size",
    "command_line",
    "extends",
    "make_chunks",
    "plan_study",
    "run_chunk",
    "run_study",
]

#: Series a chunk records for the metrics, and with ``save_series``.
RECORD = ("error", "tau")
SERIES_RECORD = ("error", "error_rate", "tau")
#: The same on a plane path (the pose task's metrics, :func:`fosmc.metrics.pose_summary`).
POSE_RECORD = ("pose_error", "position_error", "cross_track", "tau")
POSE_SERIES_RECORD = ("x", "pose_error", "position_error", "cross_track", "tau")
#: Largest automatic chunk (runs per simulate call); see :func:`auto_chunk_size`.
MAX_AUTO_CHUNK = 500


class StudyInterrupted(RuntimeError):
    """The study stopped before every chunk finished; the folder holds the finished ones."""

    def __init__(self, folder: Path, finished: int, total: int):
        self.folder, self.finished, self.total = Path(folder), finished, total
        super().__init__(f"interrupted: {finished} of {total} runs are saved in {folder}; "
                         "run the same command again to resume")


class ChunkError(RuntimeError):
    """A chunk failed for a reason that is not one of its runs' (a bug): reported, not retried."""


# ---------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class Study:
    """What to run (see the module docstring).

    Parameters
    ----------
    kind : {"montecarlo", "sweep"}
        Names the study in its manifest and summary; a Monte Carlo has no grid.
    scenario : Scenario
        The base scenario.
    controllers : sequence of str
        Registry names; default the scenario's ``controllers``.
    runs : int
        Monte Carlo draws per grid point; 0 (sweeps only): the scenario as written.
    seed : int, optional
        Master seed of the draws; default ``scenario.seed``.
    grid : sequence of GridAxis
        Sweep axes (Cartesian product).
    save_series : bool
        Keep each chunk's time series (``series/*.npz``).
    """

    kind: str
    scenario: Scenario
    controllers: tuple[str, ...] = ()
    runs: int = 0
    seed: int | None = None
    grid: tuple[GridAxis, ...] = ()
    save_series: bool = False

    def __post_init__(self) -> None:
        from fosmc.controllers import CONTROLLERS

        object.__setattr__(self, "controllers", tuple(self.controllers) or tuple(self.scenario.controllers))
        object.__setattr__(self, "grid", tuple(self.grid))
        object.__setattr__(self, "seed", int(self.scenario.seed if self.seed is None else self.seed))
        if self.kind not in ("montecarlo", "sweep"):
            raise ValueError(f"`kind` must be 'montecarlo' or 'sweep', got {self.kind!r}")
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"`--controller` names a controller twice: {list(self.controllers)}")
        if int(self.runs) != self.runs or self.runs < 0:
            raise ValueError(f"`--runs` must be an integer >= 0, got {self.runs!r}")
        if not 0 <= self.seed <= 2**63 - 1:  # what every writer of the study's table stores (Parquet's int64)
            raise ValueError(f"`--seed` must lie in [0, 2**63 - 1], got {self.seed}")
        if self.kind == "montecarlo" and (self.runs < 1 or self.grid):
            raise ValueError("a Monte Carlo study needs `--runs` >= 1 and no grid")
        if self.kind == "sweep" and not self.grid:
            raise ValueError("a sweep needs at least one `--grid PATH=SPEC`")

    @property
    def record(self) -> tuple[str, ...]:
        if self.scenario.reference.task == "pose":
            return POSE_SERIES_RECORD if self.save_series else POSE_RECORD
        return SERIES_RECORD if self.save_series else RECORD

    @property
    def key(self) -> tuple[str, ...]:
        """Columns that identify a row."""
        return ("controller", "point", "run") if self.grid else ("controller", "run")

    def spec(self) -> dict:
        """JSON-compatible description of everything the results depend on."""
        return {
            "kind": self.kind,
            "scenario": self.scenario.to_dict(),
            "controllers": list(self.controllers),
            "runs": self.runs,
            "seed": self.seed,
            "grid": [{"path": a.path, "values": list(a.values)} for a in self.grid],
            "save_series": self.save_series,
            "record": list(self.record),
            "fosmc_version": __version__,
        }


@dataclass(frozen=True)
class RunSpec:
    """One run (point, run) of a plan, with its scenario and its leading table columns."""

    point: int
    run: int
    scenario: Scenario
    columns: dict
    group: int


@dataclass(frozen=True)
class Plan:
    """A study expanded into validated runs, with its spec and hash."""

    study: Study
    runs: tuple[RunSpec, ...]
    spec: dict
    spec_hash: str
    leading: tuple[str, ...]

    @property
    def n_tasks(self) -> int:
        return len(self.runs) * len(self.study.controllers)

    def keys(self) -> set[tuple]:
        if self.study.grid:
            return {(c, r.point, r.run) for c in self.study.controllers for r in self.runs}
        return {(c, r.run) for c in self.study.controllers for r in self.runs}


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _plan_digest(runs) -> str:
    """Hash of the runs of a plan: what each (point, run) simulates."""
    return _digest([[r.point, r.run, r.scenario.to_dict()] for r in runs])


def extends(plan: Plan, old_spec: dict) -> bool:
    """Whether the study ``old_spec`` (a manifest's ``spec``) is ``plan`` with fewer Monte Carlo draws.

    True when every field but ``runs`` is equal, the old study drew ``1 <= n <`` ``plan``'s
    runs, and its plan hash equals that of ``plan``'s runs with index below ``n``: each draw
    depends only on the seed and its index, so the old rows are rows of the new study.
    """
    n = old_spec.get("runs")
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n < plan.study.runs:
        return False
    rest = lambda spec: {k: v for k, v in spec.items() if k not in ("runs", "plan_hash")}  # noqa: E731
    if rest(old_spec) != rest(plan.spec):
        return False
    return old_spec.get("plan_hash") == _plan_digest([r for r in plan.runs if r.run < n])


def _check_reference(scenario: Scenario) -> None:
    from fosmc.problem import check_reference

    check_reference(scenario)


def plan_study(study: Study) -> Plan:
    """Every run of ``study`` with its scenario, validated before anything runs.

    Raises
    ------
    ScenarioError
        For a grid combination or a draw that is not a valid scenario, or a grid path the
        Monte Carlo draws would overwrite.
    ValueError
        For a reference that crosses the chart's singular set (a structural error every
        run of a batch would share).
    """
    from fosmc.memory import check_study
    from fosmc.problem import batch_key

    base = study.scenario
    n_points = math.prod(len(a.values) for a in study.grid) if study.grid else 1
    check_study(n_points * max(study.runs, 1), base.time.n_steps, study.record)  # before planning anything
    points = grid_scenarios(base, study.grid) if study.grid else [base]
    overrides = grid_points(study.grid) if study.grid else [{}]
    grid_paths = [a.path for a in study.grid]
    groups: dict[tuple, int] = {}
    runs: list[RunSpec] = []
    draw_names: list[str] = []
    for p, (point, values) in enumerate(zip(points, overrides)):
        if study.runs:
            taken = replaced_paths(point.uncertainty) + ("seed",)
            for path in grid_paths:
                for other in taken:
                    if path == other or path.startswith(other + ".") or other.startswith(path + "."):
                        source = "the run's seed" if other == "seed" else f"`uncertainty` (it sets `{other}`)"
                        raise ScenarioError(f"`--grid {path}` is also drawn by {source} in every Monte Carlo run "
                                            f"(--runs {study.runs}); the draw would replace the grid value")
        key = batch_key(point)
        if key not in groups:
            _check_reference(point)
            groups[key] = len(groups)
        head = {"point": p, **{f"grid.{k}": v for k, v in values.items()}} if study.grid else {}
        for r in range(max(study.runs, 1)):
            if study.runs:
                try:
                    scenario, draws = run_scenario(point, study.seed, r)
                except ScenarioError as exc:
                    where = f"Monte Carlo run {r}" + (f" of grid point {p}" if study.grid else "")
                    raise ScenarioError(f"{where}: {exc}") from None
            else:
                scenario, draws = apply_overrides(point, {"uncertainty": None}), {}
            for name in draws:
                if f"draw.{name}" not in draw_names:
                    draw_names.append(f"draw.{name}")
            columns = {**head, "run": r, "seed": scenario.seed, **{f"draw.{k}": v for k, v in draws.items()}}
            runs.append(RunSpec(point=p, run=r, scenario=scenario, columns=columns, group=groups[key]))
    spec = study.spec()
    spec["plan_hash"] = _plan_digest(runs)
    leading = ("controller",) + (("point",) + tuple(f"grid.{k}" for k in grid_paths) if study.grid else ()) \
        + ("run", "seed") + tuple(draw_names)
    return Plan(study=study, runs=tuple(runs), spec=spec, spec_hash=_digest(spec), leading=leading)


# ---------------------------------------------------------------------------- chunks
@dataclass(frozen=True)
class ChunkJob:
    """One simulate call: runs of one controller that share a batch key."""

    chunk_id: str
    controller: str
    keys: tuple[tuple[int, int], ...]
    scenarios: tuple[Scenario, ...]
    record: tuple[str, ...]
    save_series: bool
    #: The study's name of each run ("run 8", "run 2 of grid point 3"), for messages.
    labels: tuple[str, ...] = ()
    #: Per simulated run, the (point, run) keys of the runs that share its result
    #: (fosmc.experiments.engine.reuse); their rows are written from it.
    copies: tuple[tuple[tuple[int, int], ...], ...] = ()


@dataclass(frozen=True)
class ChunkOutput:
    """What a worker sends back: per-run metrics, success, message, and optionally series."""

    chunk_id: str
    metrics: list[dict[str, float]]
    success: list[bool]
    message: list[str]
    series: dict[str, np.ndarray] | None = None
    wall: float = 0.0
    cpu: float = 0.0


def auto_chunk_size(n_runs: int, workers: int) -> int:
    """Runs per chunk when none is given: about two chunks per worker, at most :data:`MAX_AUTO_CHUNK`.

    Large batches amortise the per-step Python overhead of ``simulate`` (throughput per
    process grows until a few hundred runs per batch; see BENCHMARKS.md, section ``scale``);
    two chunks per worker balance the load, move the progress bar and bound what an
    interrupt discards. A 500-run chunk of the 20 s paper scenario holds about 1 GB of
    recorded series while it runs.
    """
    return max(1, min(MAX_AUTO_CHUNK, math.ceil(n_runs / (2 * max(1, workers)))))


def make_chunks(plan: Plan, chunk_size: int, done: set[tuple] = frozenset()) -> list[ChunkJob]:
    """The chunks of the tasks not in ``done``: per controller and batch group, ``chunk_size`` runs each."""
    if int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"`--chunk-size` must be an integer >= 1, got {chunk_size!r}")
    from fosmc.experiments.engine.reuse import shared_runs

    study = plan.study
    jobs = []
    for controller in study.controllers:
        pending = [r for r in plan.runs
                   if ((controller, r.point, r.run) if study.grid else (controller, r.run)) not in done]
        # Runs this controller cannot tell apart (a sweep of another controller's gains) run once.
        copies = shared_runs(pending, controller)
        for group in sorted({r.group for r in plan.runs}):
            todo = [r for r in pending if r.group == group and (r.point, r.run) in copies]
            for start in range(0, len(todo), chunk_size):
                part = todo[start:start + chunk_size]
                keys = tuple((r.point, r.run) for r in part)
                digest = _digest([plan.spec_hash, controller, [list(k) for k in keys]])[:10]
                chunk_id = f"{controller}-p{keys[0][0]:04d}-r{keys[0][1]:06d}-n{len(keys):05d}-{digest}"
                labels = tuple(f"run {r.run} of grid point {r.point}" if study.grid else f"run {r.run}" for r in part)
                shared = tuple(copies[k] for k in keys)
                jobs.append(ChunkJob(chunk_id=chunk_id, controller=controller, keys=keys,
                                     scenarios=tuple(r.scenario for r in part), record=study.record,
                                     save_series=study.save_series, labels=labels,
                                     copies=shared if any(shared) else ()))
    return jobs


def _metrics(results: list) -> list[dict[str, float] | None]:
    """Metrics of every ``(result, b)`` item (None stays None), one :func:`fosmc.metrics.summary` per result.

    The metrics of a run do not depend on its batch (:mod:`fosmc.metrics`: one pass per run
    and channel, in time order), so the batch is summarised as a whole, without copies.
    """
    from fosmc.metrics import summary

    tables: dict[int, dict] = {}
    out = []
    for item in results:
        if item is None:
            out.append(None)
            continue
        result, b = item
        if id(result) not in tables:
            tables[id(result)] = summary(result)
        out.append({k: float(v[b]) for k, v in tables[id(result)].items()})
    return out


def _failure(exc: Exception) -> str:
    """The message of a run whose simulate call raised."""
    if isinstance(exc, ValueError):  # the run's problem could not be built
        return f"not simulated: {exc}"
    return f"raised {type(exc).__name__}: {exc}"


def _relabel(message: str, b: int, label: str | None) -> str:
    """``message`` with the batch index ``run b`` replaced by the study's name of the run."""
    if label is None or f"run {b}" not in message:  # most messages name no run: no pattern to compile
        return message
    return re.sub(rf"\brun {b}\b", label, message)


class _RunFailed(Exception):
    """A batch could not be built or integrated because of (one of) its runs."""


def _simulate_batch(scenarios, controller: str, record):
    """Simulate a batch; :class:`_RunFailed` for the two failures a run can cause, see :func:`run_chunk`."""
    from fosmc.controllers import build_controller
    from fosmc.integrators import IntegrationError
    from fosmc.problem import Problem
    from fosmc.simulation import simulate

    try:  # a run that cannot be built: initial heading in the singular band, gains out of range, ...
        problem = Problem.from_scenarios(list(scenarios))
        ctrl = build_controller(controller, problem)
    except ValueError as exc:
        raise _RunFailed(_failure(exc)) from exc
    try:
        return simulate(problem, ctrl, record=record)
    except IntegrationError as exc:  # RK45 cannot meet its tolerance on a run
        raise _RunFailed(_failure(exc)) from exc


def run_chunk(job: ChunkJob) -> ChunkOutput:
    """Simulate one chunk and compute its metrics (the function executors run on workers).

    Raises
    ------
    ChunkError
        For anything but a run that cannot be built or integrated (see the module docstring).
    """
    from fosmc.memory import MemoryRefused

    start, cpu = time.perf_counter(), time.thread_time()  # this thread: right on a thread pool too
    B = len(job.scenarios)
    labels = job.labels if len(job.labels) == B else (None,) * B
    try:
        try:
            batch = _simulate_batch(job.scenarios, job.controller, job.record)
            results = [(batch, b) for b in range(B)]
            failures = [None] * B
        except _RunFailed as exc:
            # The batch failed as a whole because of one run: simulate the runs one by one so the
            # others are kept (bit for bit: simulate is batch-invariant) and each culprit is
            # recorded with success = False and the reason.
            if B == 1:
                results, failures = [None], [str(exc)]
            else:
                results, failures = [], []
                for scenario in job.scenarios:
                    try:
                        results.append((_simulate_batch([scenario], job.controller, job.record), 0))
                        failures.append(None)
                    except _RunFailed as exc_run:
                        results.append(None)
                        failures.append(str(exc_run))
    except MemoryRefused:
        raise
    except Exception as exc:
        runs = ", ".join(labels[:3]) + (", ..." if B > 3 else "") if labels[0] is not None else f"{B} runs"
        raise ChunkError(f"chunk {job.chunk_id} ({job.controller}, {runs}) failed: {type(exc).__name__}: {exc}. "
                         "This is not a property of a run but a fault in fosmc; the finished chunks are saved. "
                         "Please report it with the command and scenario") from None
    metrics, success, message = [], [], []
    for item, failure, label, values in zip(results, failures, labels, _metrics(results)):
        if item is None:
            metrics.append({})
            success.append(False)
            message.append(_relabel(failure, 0, label))  # a failure is raised by a batch of one
        else:
            result, b = item
            metrics.append(values)
            success.append(bool(result.success[b]))
            message.append(_relabel(result.message[b], b, label))
    series = None
    if job.save_series:
        n_t = job.scenarios[0].time.n_steps + 1
        t = next((it[0].t for it in results if it is not None), np.arange(n_t) * job.scenarios[0].time.step)
        series = {"t": t, "point": np.array([k[0] for k in job.keys]), "run": np.array([k[1] for k in job.keys])}
        from fosmc.memory import WIDTHS

        for name in job.record:
            columns = []
            done = next((it[0][name] for it in results if it is not None), None)
            trailing = done.shape[2:] if done is not None else ((2,) if WIDTHS.get(name, 2) == 2 else
                                                                 ((WIDTHS[name],) if WIDTHS[name] > 1 else ()))
            for item in results:
                if item is None:
                    columns.append(np.full((n_t, 1) + trailing, np.nan))  # a failed run: NaN of the series' shape
                else:
                    columns.append(item[0][name][:, item[1]:item[1] + 1])
            series[name] = np.concatenate(columns, axis=1)
    return ChunkOutput(chunk_id=job.chunk_id, metrics=metrics, success=success, message=message, series=series,
                       wall=time.perf_counter() - start, cpu=time.thread_time() - cpu)


def _rows(by_key: dict, job: ChunkJob, output: ChunkOutput) -> pd.DataFrame:
    import pandas as pd

    rows = []
    for key, metrics, ok, message in zip(job.keys, output.metrics, output.success, output.message):
        rows.append({"controller": job.controller, **by_key[key].columns, **metrics, "success": ok, "message": message})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- the driver
@dataclass
class StudyResult:
    """A finished study: its table (one row per run and controller) and where it lives."""

    table: pd.DataFrame
    folder: Path
    plan: Plan
    resumed: bool
    chunks_run: int
    runs_skipped: int
    wall: float
    outputs: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _manifest(plan: Plan, command: str | None) -> dict:
    return {
        "format": "fosmc-study/1",
        "command": command if command is not None else "(python API)",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "fosmc_version": __version__,
        "spec_hash": plan.spec_hash,
        "tasks": plan.n_tasks,
        "spec": plan.spec,
    }


def assemble(plan: Plan, store: StudyStore) -> pd.DataFrame:
    """The table of every finished run of ``plan`` in ``store`` (sorted, deduplicated)."""
    from fosmc.metrics import METRICS

    return store.assemble(plan.study.key, plan.study.controllers, plan.leading, METRICS, ("success", "message"))


def run_study(
    study: Study,
    out: str | Path,
    executor: Executor | None = None,
    *,
    chunk_size: int | None = None,
    force: bool = False,
    plot: bool = True,
    command: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_chunk: Callable[[int, ChunkJob, ChunkOutput], None] | None = None,
    plan: Plan | None = None,
    on_note: Callable[[str], None] | None = None,
    overrides: dict | None = None,
) -> StudyResult:
    """Run (or resume) ``study`` into the folder ``out``; return the assembled table.

    Parameters
    ----------
    study : Study
    out : path
        Results folder (see :mod:`fosmc.experiments.engine.store` for its layout).
    executor : Executor, optional
        Where chunks run; default a :class:`~fosmc.experiments.engine.executors.LocalExecutor`
        with one process per CPU. It is entered (started) and closed here.
    chunk_size : int, optional
        Runs per chunk; default :func:`auto_chunk_size`. Results do not depend on it.
    force : bool
        Discard a different study found in ``out`` instead of refusing.
    plot : bool
        Write the figures.
    command : str, optional
        The command line, recorded in the manifest.
    progress : callable, optional
        ``progress(finished_tasks, total_tasks)`` after each chunk (and once at the start).
    on_chunk : callable, optional
        ``on_chunk(n_written, job, output)`` after each chunk file is written (a hook for
        tests and logging; raising ``KeyboardInterrupt`` there acts as Ctrl-C).
    plan : Plan, optional
        ``plan_study(study)``, if already computed.
    on_note : callable, optional
        ``on_note(text)`` for each note on opening the folder (a damaged, unrecorded or
        missing chunk recomputed, a stale lock taken over); also in ``StudyResult.notes``.
    overrides : dict, optional
        The ``--set PATH=VALUE`` the scenario was changed by, listed in the manifest (the
        spec holds their effect already, so they do not change what the study is).

    Raises
    ------
    ScenarioError, ValueError
        Before anything runs, for an invalid study.
    StudyFolderError
        If ``out`` holds another study or a damaged manifest and ``force`` is False, or another
        process is writing it (:class:`~fosmc.experiments.engine.store.StudyLocked`).
    OutputFolderError
        If ``out`` is not new and not a folder fosmc made (whatever ``force`` says).
    MemoryRefused
        If the chunks in flight would not fit in memory.
    ChunkError
        If a chunk fails for a reason that is not one of its runs'.
    StudyInterrupted
        On Ctrl-C; the folder keeps every finished chunk.
    """
    from fosmc.experiments.engine.reuse import expand
    from fosmc.experiments.engine.summary import write_outputs

    from fosmc.experiments.engine.store import StudyStore
    from fosmc.memory import check_study
    from fosmc.outdir import claim

    start = time.perf_counter()
    plan = plan or plan_study(study)
    store = StudyStore(out)
    claim(store.root, "study", force)  # a user's folder is refused before anything is written
    with store.lock():  # a second process writing this folder is refused
        manifest = {**_manifest(plan, command), "overrides": dict(overrides or {})}
        resumed = store.open(manifest, force=force, extends=lambda old: extends(plan, old))
        notes = list(store.notes)
        if on_note is not None:
            for note in notes:
                on_note(note)
        done = store.finished_keys(study.key) & plan.keys()
        total, finished = plan.n_tasks, len(done)
        if progress is not None:
            progress(finished, total)
        executor = executor or LocalExecutor()
        written = 0
        by_key = {(r.point, r.run): r for r in plan.runs}
        if finished < total:
            try:
                with executor:
                    # Sized once the executor is up: a remote cluster's worker count is known only then.
                    size = chunk_size if chunk_size is not None else auto_chunk_size(total - finished, executor.workers)
                    check_study(len(plan.runs), max(r.scenario.time.n_steps for r in plan.runs), study.record,
                                chunk_size=size, workers=executor.workers)
                    jobs = make_chunks(plan, size, done)
                    # A file of the user's where a chunk goes is refused before anything runs.
                    store.ledger.refuse_foreign([f"chunks/{j.chunk_id}.csv" for j in jobs], "a chunk must be written")
                    outputs = executor.map_unordered(run_chunk, jobs, keys=[j.chunk_id for j in jobs])
                    try:
                        for index, output in outputs:
                            job, output = expand(jobs[index], output)  # rows of the runs that share a result
                            store.write_chunk(job.chunk_id, _rows(by_key, job, output), output.series)
                            written += 1
                            finished += len(job.keys)
                            if progress is not None:
                                progress(finished, total)
                            if on_chunk is not None:
                                on_chunk(written, job, output)
                    finally:
                        outputs.close()
            except KeyboardInterrupt:
                raise StudyInterrupted(store.root, finished, total) from None
        table = assemble(plan, store)
        paths = write_outputs(plan, store, table, plot=plot)
    return StudyResult(table=table, folder=store.root, plan=plan, resumed=resumed, chunks_run=written,
                       runs_skipped=len(done), wall=time.perf_counter() - start, outputs=paths, notes=notes)


def command_line() -> str:
    """This process's command line, for manifests."""
    return " ".join(Path(sys.argv[0]).name if i == 0 else a for i, a in enumerate(sys.argv))
