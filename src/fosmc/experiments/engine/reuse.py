"""Runs a controller cannot tell apart are simulated once: a sweep of ``ntsmc.*`` does not rerun ``proposed``.

Each controller reads its own gain section of the scenario and nothing of the others':
the proposed family reads ``[controller]``, NTSMC reads ``[ntsmc]``. Everything else (the
robot, the reference, the disturbance, the time grid, the seed, ...) reaches every
controller through the plant and the problem. So two runs of a study whose scenarios
differ only in

* the gain sections of *other* controllers, or
* fields no simulation reads (``name``, ``description``, ``controllers``, ``uncertainty``:
  the Monte Carlo draws are already applied to each run's scenario),

give the same result for that controller, bit for bit: :func:`fosmc.simulation.simulate` is
deterministic and batch-invariant (its tests hold it so). :func:`shared_runs` groups such
runs; :func:`fosmc.experiments.engine.study.make_chunks` simulates one run per group and
:func:`expand` writes its row (and series) for every run of the group, so the table is
exactly what rerunning would have given, only cheaper.

A controller's gain sections come from its registry entry when it declares them (the
``section`` of its :class:`~fosmc.controllers.ControllerSpec`, or a ``sections`` attribute),
else from the shipped names. A controller that declares nothing (one registered by a user
without a section) is assumed to read every field and is rerun at every grid point;
:func:`describe` says so.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:
    from fosmc.config import Scenario
    from fosmc.experiments.engine.study import ChunkJob, ChunkOutput, Plan

__all__ = ["UNREAD", "controller_sections", "gain_sections", "ignored_fields", "shared_runs", "expand", "describe"]

#: Top-level scenario fields that no simulation reads.
UNREAD = ("name", "description", "controllers", "uncertainty")

def controller_sections(name: str) -> tuple[str, ...] | None:
    """The top-level scenario section holding ``name``'s gains, or None when it declares none
    (an unknown controller, or one that may read any field)."""
    from fosmc.controllers import CONTROLLERS

    section = getattr(CONTROLLERS.get(name), "section", None)
    return (section,) if section else None


def gain_sections() -> set[str]:
    """Every gain section some registered controller owns."""
    from fosmc.controllers import CONTROLLERS

    out: set[str] = set()
    for name in CONTROLLERS:
        out.update(controller_sections(name) or ())
    return out


def ignored_fields(name: str) -> tuple[str, ...]:
    """Top-level fields that cannot change a simulation of controller ``name``."""
    own = controller_sections(name)
    others = () if own is None else tuple(sorted(gain_sections() - set(own)))
    return UNREAD + others


def _digest(scenario: "Scenario", ignored: Sequence[str]) -> str:
    data = {k: v for k, v in scenario.to_dict().items() if k not in ignored}
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def shared_runs(runs: Sequence, controller: str) -> dict[tuple[int, int], tuple[tuple[int, int], ...]]:
    """Group runs (``RunSpec``\\ s, in plan order) that controller ``controller`` cannot tell apart.

    Returns
    -------
    dict
        (point, run) of the first run of each group -> the (point, run) of the others,
        for every group (an empty tuple when the run has no twin).
    """
    ignored = ignored_fields(controller)
    first: dict[str, tuple[int, int]] = {}
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for r in runs:
        key = (r.point, r.run)
        digest = _digest(r.scenario, ignored)
        if digest in first:
            groups[first[digest]].append(key)
        else:
            first[digest] = key
            groups[key] = []
    return {k: tuple(v) for k, v in groups.items()}


def expand(job: "ChunkJob", output: "ChunkOutput") -> tuple["ChunkJob", "ChunkOutput"]:
    """The chunk with each simulated run's outcome repeated for the runs that share it."""
    copies = getattr(job, "copies", ())
    if not copies or not any(copies):
        return job, output
    order = [i for i, extra in enumerate(copies) for _ in range(1 + len(extra))]
    keys = tuple(k for key, extra in zip(job.keys, copies) for k in (key, *extra))
    scenarios = tuple(job.scenarios[i] for i in order)
    series = None
    if output.series is not None:
        series = {"t": output.series["t"], "point": np.array([k[0] for k in keys]),
                  "run": np.array([k[1] for k in keys])}
        for name, value in output.series.items():
            if name not in series:
                series[name] = value[:, order]
    new_output = replace(output, metrics=[output.metrics[i] for i in order], success=[output.success[i] for i in order],
                         message=[output.message[i] for i in order], series=series)
    changes = {"keys": keys, "scenarios": scenarios, "copies": ()}
    labels = getattr(job, "labels", ())
    if labels:  # the study's name of each run, for messages: a copy is named as itself
        grid = "grid point" in labels[0]
        changes["labels"] = tuple(f"run {r} of grid point {p}" if grid else f"run {r}" for p, r in keys)
    return replace(job, **changes), new_output


def describe(plan: "Plan") -> list[str]:
    """One line per controller of a sweep: how many runs it simulates, and why (not) fewer."""
    study = plan.study
    if not study.grid:
        return []
    lines = []
    swept = sorted({a.path.split(".")[0] for a in study.grid})
    for name in study.controllers:
        groups = shared_runs(plan.runs, name)
        n, total = len(groups), len(plan.runs)
        own = controller_sections(name)
        if own is None:
            lines.append(f"{name}: {total} runs — it declares no gain section, so it may read any field and is "
                         "simulated at every grid point")
        elif n < total:
            lines.append(f"{name}: {n} of {total} runs simulated — it reads [{', '.join(own)}] and not the swept "
                         f"{', '.join(s for s in swept if s in ignored_fields(name))}, so grid points that differ "
                         "only there share one run")
    return lines
