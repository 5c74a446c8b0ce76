"""Extra sections of the reproduction's report, contributed by other modules.

A **section provider** is a function ``section(context) -> (markdown, [figure paths])`` or
``section(context) -> (markdown, [figure paths], data)``:

* ``context`` is a :class:`ReportContext`: the result folder being written (figures go
  there), the base scenario, quick mode, the worker count, the analysis of the main runs
  (read-only) and a loader for their saved series;
* ``markdown`` is the section's text. It starts with a level-2 heading (``## Title``) and
  may use headings, paragraphs, ``-`` lists, ``|`` tables, ``>`` notes, ``**bold**``,
  ```code```, ``[links](…)`` and images ``![caption](file.png)`` (the subset
  :func:`fosmc.render.parse_markdown` reads, rendered to both ``report.md`` and the
  self-contained ``report.html``);
* the figure paths are the files the section wrote (PNG, inside ``context.folder``, or
  anywhere: a file outside the folder is copied in). A figure the markdown does not show
  with ``![…](…)`` is appended to the section;
* ``data`` (optional) is a JSON-compatible dict of the numbers the markdown states, kept in
  ``report.json`` under the section (``sections[i]["data"]``), so that every number of the
  report's prose can be read back from ``report.json`` (the README's findings are generated
  from it, ``tools/findings.py``). A ``"claims_over_draws"`` entry (see
  :func:`fosmc.experiments.reproduction.paper_claims.merge_distribution`) gives the report's claims their
  verdicts over a distribution instead of one run.

**Wiring one in** is one line in :data:`SECTIONS`, a ``"module:function"`` string (imported
only when the report is built)::

    SECTIONS = [
        "fosmc.experiments.physics:section",
    ]

A provider that raises does not lose the reproduction: its section in the report says it
failed and why, the report is marked incomplete, and ``fosmc reproduce`` exits 1. Each
provider's wall time is listed in the report's timing section; keep them within the
reproduction's budget (quick ≤ 10 s, full ≤ 60 s overall). ``reproduce(sections=[...])``
takes callables or strings in place of :data:`SECTIONS` (tests, notebooks).
"""

from __future__ import annotations

import dataclasses
import importlib
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence, Union

from fosmc._json import jsonable
from fosmc.config import Scenario
from fosmc.result import Result

__all__ = ["SECTIONS", "ReportContext", "SectionProvider", "context_value", "numbers_section", "resolve", "run_sections",
           "short_name"]

#: The section providers of the report, in order ("module:function" or a callable).
SECTIONS: list[Union[str, Callable]] = [
    "fosmc.experiments.physics:section",  # [physics] issue 10: the controllers on MuJoCo
    "fosmc.experiments.regimes.report:section",  # [science] issue 11: where the paper's pieces matter
    "fosmc.experiments.pose:section",  # [pose] issue 18: full pose on paths the chart cannot follow
    "fosmc.experiments.tournament.report:section",  # [rivals] issue 19: against the standard methods
]

SectionProvider = Callable[["ReportContext"], tuple[str, Sequence[Union[str, Path]]]]


@dataclass(frozen=True)
class ReportContext:
    """What a section provider gets.

    Attributes
    ----------
    folder : Path
        The result folder being written (a temporary folder renamed into place at the end),
        an absolute path: write figures here.
    scenario : Scenario
        The base scenario of Table 1 (already shortened in quick mode).
    quick : bool
        Quick mode: keep the section's own simulations short.
    workers : int
        Worker processes the reproduction used (a hint for a section's own runs).
    analysis : dict
        The analysis of the main runs (:func:`fosmc.experiments.reproduction.analysis.analyse`); read-only.
    runs : Path
        Folder of the saved runs (``<key>.npz`` + ``.json``).
    source : str
        The scenario as the command named it (a shipped name or a TOML path).
    executor : Executor, optional
        The reproduction's executor, started and still open: a section's own runs go there
        (warm workers, no second pool). Not sent along when the section itself runs on a
        worker (see :func:`run_sections`).
    """

    folder: Path
    scenario: Scenario
    quick: bool
    workers: int
    analysis: dict = field(repr=False)
    runs: Path = Path()
    source: str = "paper"
    executor: Any = field(default=None, repr=False, compare=False)

    def load(self, key: str) -> Result | None:
        """The saved Result of run ``key`` (e.g. ``"proposed"``), or None if it was not saved."""
        if not (self.runs / f"{key}.json").is_file():
            return None
        return Result.load(self.runs / key)


def context_value(context: Any, key: str, default=None):
    """``context[key]`` of a dict context, ``context.key`` of a :class:`ReportContext` (or any object)."""
    if isinstance(context, dict):
        return context.get(key, default)
    return getattr(context, key, default)


def numbers_section(context: Any, compute: Callable, figures: Callable, markdown: Callable) -> tuple[str, list[Path], dict]:
    """A provider's triple from its three parts: ``compute(context)`` → data (its ``"series"`` for the
    figures only), ``figures(data, folder)`` → paths, ``markdown(numbers)`` → text.

    The folder is the context's ``folder`` (or ``out``, default the current folder). The returned
    numbers are ``data`` without its series, so ``markdown(numbers)`` gives the same text again.
    """
    folder = Path(context_value(context, "folder") or context_value(context, "out") or ".")
    folder.mkdir(parents=True, exist_ok=True)
    data = compute(context)
    figs = figures(data, folder)
    numbers = {k: v for k, v in data.items() if k != "series"}
    return markdown(numbers), figs, numbers


def resolve(provider: Union[str, Callable]) -> tuple[str, Callable]:
    """(name, function) of a provider given as ``"module:function"`` or as a callable."""
    if callable(provider):
        return f"{getattr(provider, '__module__', '?')}:{getattr(provider, '__qualname__', repr(provider))}", provider
    module, _, name = str(provider).partition(":")
    if not module or not name:
        raise ValueError(f"a section provider must be 'module:function', got {provider!r}")
    return str(provider), getattr(importlib.import_module(module), name)


def _copy_in(path: Path, folder: Path) -> str:
    """The figure's name relative to ``folder``, copying it in when it lies outside.

    A relative ``path`` is read as Python reads any path, from the working directory (a
    provider returns ``context.folder / name``, which is relative when the folder is); only a
    path that is not there is taken as a name inside ``folder``. Joining such a path to the
    folder a second time named files that do not exist (issue 16: the default relative
    ``--out`` of ``fosmc reproduce``).
    """
    path = Path(path)
    if not path.is_absolute() and not path.exists():
        path = folder / path
    try:
        return path.resolve().relative_to(folder.resolve()).as_posix()
    except ValueError:
        shutil.copyfile(path, folder / path.name)
        return path.name


def _call(provider: Union[str, Callable], context: ReportContext) -> dict[str, Any]:
    """One provider's section dict (see :func:`run_sections`); a failure is recorded, not raised."""
    start = time.perf_counter()
    name = str(provider)
    try:
        name, fn = resolve(provider)
        returned = fn(context)
        if not isinstance(returned, tuple) or len(returned) not in (2, 3):
            raise TypeError("a section provider must return (markdown, [figure paths]) or (markdown, [figure "
                            f"paths], data), got {type(returned).__name__}")
        markdown, figures, data = (*returned, None) if len(returned) == 2 else returned
        if not isinstance(markdown, str):
            raise TypeError(f"a section provider must return (markdown str, [figure paths]), got "
                            f"{type(markdown).__name__} for the markdown")
        if data is not None and not isinstance(data, dict):
            raise TypeError(f"a section provider's data must be a dict, got {type(data).__name__}")
        names = [_copy_in(Path(p), context.folder) for p in figures]
        return {"provider": name, "markdown": markdown, "figures": names, "data": jsonable(data or {}),
                "wall_time_s": time.perf_counter() - start, "error": None}
    except Exception as exc:  # shown in the report, which is marked incomplete
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        return {"provider": name, "markdown": "", "figures": [], "data": {},
                "wall_time_s": time.perf_counter() - start, "error": f"{type(exc).__name__}: {exc}\n{tail}"}


def call_provider(task: tuple[str, ReportContext]) -> dict[str, Any]:
    """:func:`_call` on ``(provider, context)``: the function a worker runs for an offloaded section."""
    return _call(*task)


def offloaded(provider: Union[str, Callable]) -> bool:
    """True for a ``"module:function"`` provider whose function sets ``offload = True``.

    Such a section runs its own simulations in the process that calls it and does not use
    ``context.executor``; :func:`run_sections` runs it on one of the executor's workers while
    the other sections run here.
    """
    if callable(provider):
        return False
    try:
        return bool(getattr(resolve(provider)[1], "offload", False))
    except Exception:  # noqa: BLE001 - an unresolvable provider fails in _call, where it is reported
        return False


def short_name(provider) -> str:
    """"physics" for "fosmc.experiments.physics:section", "regimes" for "fosmc.experiments.regimes.report:section", else the function's name."""
    if isinstance(provider, str):
        module, _, name = provider.partition(":")
    else:
        module, name = getattr(provider, "__module__", ""), getattr(provider, "__name__", str(provider))
    parts = module.split(".")
    leaf = parts[-2] if len(parts) > 1 and parts[-1] == "report" else parts[-1]  # a study's package/report.py
    return leaf.removesuffix("_report") if name == "section" or not name else name


def run_sections(providers: Sequence[Union[str, Callable]], context: ReportContext,
                 progress: Callable[[int, int, str], None] | None = None) -> list[dict[str, Any]]:
    """Call every provider; return one JSON-compatible dict each, in the order of ``providers``.

    ``progress(done, total, stage)`` (:mod:`fosmc.progress`) is called at the start and as
    each section finishes, naming the sections still running.

    Keys: ``provider``, ``markdown``, ``figures`` (names relative to ``context.folder``),
    ``data`` (the provider's numbers, ``{}`` if it gave none), ``wall_time_s`` and ``error`` (None, or the exception and the last lines of its traceback).
    With an executor of more than one worker in ``context``, the :func:`offloaded` sections run
    on it, each as one task, beside the others (which run here and may send their runs to the
    same workers); their markdown and figures do not depend on where they run.
    """
    executor = context.executor
    away = [i for i, p in enumerate(providers) if executor is not None and executor.workers > 1 and offloaded(p)]
    results: dict[int, dict[str, Any]] = {}
    worker = None
    names = [short_name(p) for p in providers]

    def said() -> None:
        if progress is not None:
            left = [names[i] for i in range(len(providers)) if i not in results]
            progress(len(results), len(providers), "report sections" + (f": {', '.join(left)}" if left else ""))

    said()
    if away:
        import threading

        remote = dataclasses.replace(context, executor=None)  # an executor is not picklable
        tasks = [(str(providers[i]), remote) for i in away]

        def consume() -> None:
            # A thread waits for the offloaded sections; the caller's thread goes on with the others.
            start = time.perf_counter()
            try:
                for index, section in executor.map_unordered(call_provider, tasks,
                                                             keys=[f"section-{i}" for i in away]):
                    results[away[index]] = section
                    said()
            except BaseException as exc:  # noqa: BLE001 - the pool broke: those sections failed
                for i in away:
                    results.setdefault(i, {"provider": str(providers[i]), "markdown": "", "figures": [], "data": {},
                                           "wall_time_s": time.perf_counter() - start,
                                           "error": f"{type(exc).__name__}: {exc}"})

        worker = threading.Thread(target=consume, name="fosmc-sections", daemon=True)
        worker.start()
    for i, provider in enumerate(providers):
        if i not in away:
            results[i] = _call(provider, context)
            said()
    if worker is not None:
        worker.join()
    return [results[i] for i in range(len(providers))]
