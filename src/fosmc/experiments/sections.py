"""Extra sections of the reproduction's report, contributed by other modules.

A **section provider** is a function ``section(context) -> (markdown, [figure paths])``:

* ``context`` is a :class:`ReportContext`: the result folder being written (figures go
  there), the base scenario, quick mode, the worker count, the analysis of the main runs
  (read-only) and a loader for their saved series;
* ``markdown`` is the section's text. It starts with a level-2 heading (``## Title``) and
  may use headings, paragraphs, ``-`` lists, ``|`` tables, ``>`` notes, ``**bold**``,
  ```code```, ``[links](…)`` and images ``![caption](file.png)`` (the subset
  :func:`fosmc.report.parse_markdown` reads, rendered to both ``report.md`` and the
  self-contained ``report.html``);
* the figure paths are the files the section wrote (PNG, inside ``context.folder``, or
  anywhere: a file outside the folder is copied in). A figure the markdown does not show
  with ``![…](…)`` is appended to the section.

**Wiring one in** is one line in :data:`SECTIONS`, a ``"module:function"`` string (imported
only when the report is built)::

    SECTIONS = [
        "fosmc.experiments.physics_report:section",
    ]

A provider that raises does not lose the reproduction: its section in the report says it
failed and why, the report is marked incomplete, and ``fosmc reproduce`` exits 1. Each
provider's wall time is listed in the report's timing section; keep them within the
reproduction's budget (quick ≤ 10 s, full ≤ 60 s overall). ``reproduce(sections=[...])``
takes callables or strings in place of :data:`SECTIONS` (tests, notebooks).
"""

from __future__ import annotations

import importlib
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence, Union

from fosmc.config import Scenario
from fosmc.result import Result

__all__ = ["SECTIONS", "ReportContext", "SectionProvider", "resolve", "run_sections"]

#: The section providers of the report, in order ("module:function" or a callable).
SECTIONS: list[Union[str, Callable]] = [
    "fosmc.experiments.physics_report:section",  # [physics] issue 10: the controllers on MuJoCo
    "fosmc.experiments.regimes_report:section",  # [science] issue 11: where the paper's pieces matter
]

SectionProvider = Callable[["ReportContext"], tuple[str, Sequence[Union[str, Path]]]]


@dataclass(frozen=True)
class ReportContext:
    """What a section provider gets.

    Attributes
    ----------
    folder : Path
        The result folder being written (a temporary folder renamed into place at the end):
        write figures here.
    scenario : Scenario
        The base scenario of Table 1 (already shortened in quick mode).
    quick : bool
        Quick mode: keep the section's own simulations short.
    workers : int
        Worker processes the reproduction used (a hint for a section's own runs).
    analysis : dict
        The analysis of the main runs (:func:`fosmc.experiments.analysis.analyse`); read-only.
    runs : Path
        Folder of the saved runs (``<key>.npz`` + ``.json``).
    source : str
        The scenario as the command named it (a shipped name or a TOML path).
    """

    folder: Path
    scenario: Scenario
    quick: bool
    workers: int
    analysis: dict = field(repr=False)
    runs: Path = Path()
    source: str = "paper"

    def load(self, key: str) -> Result | None:
        """The saved Result of run ``key`` (e.g. ``"proposed"``), or None if it was not saved."""
        if not (self.runs / f"{key}.json").is_file():
            return None
        return Result.load(self.runs / key)


def resolve(provider: Union[str, Callable]) -> tuple[str, Callable]:
    """(name, function) of a provider given as ``"module:function"`` or as a callable."""
    if callable(provider):
        return f"{getattr(provider, '__module__', '?')}:{getattr(provider, '__qualname__', repr(provider))}", provider
    module, _, name = str(provider).partition(":")
    if not module or not name:
        raise ValueError(f"a section provider must be 'module:function', got {provider!r}")
    return str(provider), getattr(importlib.import_module(module), name)


def _copy_in(path: Path, folder: Path) -> str:
    """The figure's name relative to ``folder``, copying it in when it lies outside."""
    path = Path(path)
    if not path.is_absolute():
        path = folder / path
    try:
        return path.resolve().relative_to(folder.resolve()).as_posix()
    except ValueError:
        shutil.copyfile(path, folder / path.name)
        return path.name


def run_sections(providers: Sequence[Union[str, Callable]], context: ReportContext) -> list[dict[str, Any]]:
    """Call every provider; return one JSON-compatible dict each.

    Keys: ``provider``, ``markdown``, ``figures`` (names relative to ``context.folder``),
    ``wall_time_s`` and ``error`` (None, or the exception and the last lines of its traceback).
    """
    out = []
    for provider in providers:
        start = time.perf_counter()
        name = str(provider)
        try:
            name, fn = resolve(provider)
            markdown, figures = fn(context)
            if not isinstance(markdown, str):
                raise TypeError(f"a section provider must return (markdown str, [figure paths]), got "
                                f"{type(markdown).__name__} for the markdown")
            names = [_copy_in(Path(p), context.folder) for p in figures]
            out.append({"provider": name, "markdown": markdown, "figures": names,
                        "wall_time_s": time.perf_counter() - start, "error": None})
        except Exception as exc:  # shown in the report, which is marked incomplete
            tail = "".join(traceback.format_exception(exc)[-3:]).strip()
            out.append({"provider": name, "markdown": "", "figures": [], "wall_time_s": time.perf_counter() - start,
                        "error": f"{type(exc).__name__}: {exc}\n{tail}"})
    return out
