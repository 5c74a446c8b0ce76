"""The paper's Table 1 and Figures 1–5, reproduced beside the paper, with the checks around them.

:func:`reproduce` runs the three controllers of Table 1 — the existing controller (NTSMC), the
proposed controller with Δ = 0 and the proposed controller — on a scenario (``paper`` by
default), plus the runs that test the reproduction itself, then writes the tables, the
figures, an animation and the report. The work is split by idea:

=======================================  ================================================
module                                   holds
=======================================  ================================================
:mod:`fosmc.experiments.reproduction.paper`           Table 1 of the paper, the table's columns, the
                                         quick horizons and tolerances
:mod:`fosmc.experiments.reproduction.runplan`         the runs (:func:`plan_runs`) and running them on
                                         the shared executors (:func:`run_all`)
:mod:`fosmc.experiments.reproduction.analysis`        figures of merit, the H∞ inequality (3.9), the
                                         checks (:func:`analyse`)
:mod:`fosmc.experiments.reproduction.paper_claims`    the paper's claims as a table of comparisons
:mod:`fosmc.experiments.reproduction.scenario_text`   the reasons written in the scenario file
:mod:`fosmc.experiments.reproduction.sections`        extra report sections from other modules
:mod:`fosmc.experiments.reproduction.report`                      Markdown / HTML rendering
this module                              the command: plan → runs → figures → analysis →
                                         tables → report, published atomically
=======================================  ================================================

The names of those modules that callers used from here are re-exported.

The runs are independent, deterministic simulations; each saves its
:class:`~fosmc.result.Result` under ``runs/``; the table, the claims and the checks are then
computed *from the saved series*, so anyone can re-derive them with
:func:`fosmc.metrics.summary`. The figures are drawn in this process as soon as their runs are
saved, while the workers go on with the other runs.

Everything is written into a hidden sibling folder and renamed into place at the end
(:func:`publish`): an interrupted command leaves the previous result folder as it was and no
``table1.*`` that looks whole. A run that fails (stops early, or raises) is reported: the
folder is still written, marked *incomplete* in every table and report, and the command exits
non-zero. ``out`` must be new or a folder fosmc made (:mod:`fosmc.outdir`): a user's file
or folder is never replaced.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, Section 5, Table 1, Figures 1–5, eq. (3.9) and (5.1).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, Union

from fosmc import outdir
from fosmc._json import jsonable as _jsonable
from fosmc.config import Scenario, apply_overrides, load_scenario
from fosmc.experiments.reproduction import sections as report_sections
from fosmc.experiments.reproduction.analysis import analyse, hinf_inequality, measures, settle_window  # noqa: F401 (re-exported)
from fosmc.experiments.engine.executors import Executor, LocalExecutor, SerialExecutor
from fosmc.experiments.reproduction.paper import (  # noqa: F401 (re-exported)
    MAIN_CONTROLLERS,
    PAPER_TABLE1,
    QUICK_FINAL,
    QUICK_INTEGRATOR_FINAL,
    STEP_TOLERANCE,
    TABLE_COLUMNS,
)
from fosmc.experiments.reproduction.paper_claims import TIE, TIE_RTOL, evaluate_claims, merge_distribution  # noqa: F401
from fosmc.experiments.reproduction.runplan import (  # noqa: F401 (re-exported)
    RECORD_FULL,
    RECORD_LEAN,
    RunOutcome,
    RunSpec,
    form_name,
    other_initial,
    plan_runs,
    run_all,
)
from fosmc.experiments.reproduction.scenario_text import scenario_choices, scenario_comments, scenario_notes, scenario_text
from fosmc.plots import LABELS as PAPER_LABELS  # noqa: F401 (re-exported: row labels as the paper writes them)
from fosmc.result import Result, atomic_write_text

__all__ = [
    "MAIN_CONTROLLERS",
    "PAPER_TABLE1",
    "QUICK_FINAL",
    "STEP_TOLERANCE",
    "TABLE_COLUMNS",
    "RunSpec",
    "RunOutcome",
    "Reproduction",
    "plan_runs",
    "run_all",
    "analyse",
    "hinf_inequality",
    "scenario_choices",
    "scenario_comments",
    "scenario_notes",
    "reproduce",
    "publish",
]


# ============================================================================ writing
def write_tables(folder: Path, analysis: dict) -> list[Path]:
    """``table1.md``, ``table1.csv``, ``table1.json`` from ``analysis`` (full-precision numbers in CSV/JSON)."""
    from fosmc.experiments.reproduction.report import table1_csv, table1_markdown

    payload = {
        "title": "Table 1. L²-norm (5.1) for position tracking errors, with control effort",
        "mode": analysis["mode"],
        "complete": analysis["complete"],
        "scenario": analysis["scenario"]["name"],
        "final_s": analysis["scenario"]["final_s"],
        "step_s": analysis["scenario"]["step_s"],
        "derivative": analysis["scenario"]["derivative_form"],
        "columns": {k: {"label": label, "unit": unit} for k, label, unit in TABLE_COLUMNS},
        "rows": analysis["table1"],
    }
    paths = [folder / "table1.md", folder / "table1.csv", folder / "table1.json"]
    atomic_write_text(paths[0], table1_markdown(analysis))
    atomic_write_text(paths[1], table1_csv(analysis))
    atomic_write_text(paths[2], json.dumps(_jsonable(payload), indent=2, ensure_ascii=False) + "\n")
    return paths



def draw_figures(runs: str | os.PathLike, folder: str | os.PathLike, note: str | None,
                 derivative: tuple[str, str, str | None], which: Sequence[int] = (0, 1, 2, 3, 4, 5, 6)) -> dict[str, list[str]]:
    """Figures 1–5 (PNG and PDF), 5b, the path (6, PNG) from the saved main runs that completed, and the derivative check (0).

    Loads the series from ``runs`` (so it can run in a worker as soon as they are saved) and
    writes into ``folder``. ``derivative`` is (scenario's form, other form, key of the other
    run); ``which`` picks the figures. Returns figure number (``"0"`` for the derivative
    check, ``"path"`` for Figure 6) → file names; a figure whose runs did not complete is left out.
    """
    from fosmc import plots

    runs, folder = Path(runs), Path(folder)

    def load(key):
        if key is None or not (runs / f"{key}.json").is_file():
            return None
        res = Result.load(runs / key)
        return res if res.success[0] else None

    written: dict[str, list[str]] = {}
    numbers = [n for n in which if n not in (0, 6)]
    if numbers:
        main = {k: r for k in MAIN_CONTROLLERS if (r := load(k)) is not None}
        draw = {1: plots.figure_position_errors, 2: plots.figure_velocity_errors, 3: plots.figure_position_tracking,
                4: plots.figure_velocity_tracking, 5: plots.figure_torques}
        if main:
            for n in numbers:
                written[str(n)] = [p.name for p in plots.save_figure(draw[n](main, note=note), folder / f"figure{n}")]
                if n == 5:  # its steady-state window, a figure of its own (Figure 5b)
                    written["5"] += [p.name for p in plots.save_figure(plots.figure_torques_zoom(main, note=note),
                                                                      folder / "figure5_zoom")]
    if 6 in which:  # the path in the plane (needs the plant state, recorded for the main runs)
        main = {k: r for k in MAIN_CONTROLLERS if (r := load(k)) is not None and "x" in r}
        if main:
            written["path"] = [p.name for p in plots.save_figure(plots.figure_path(main, note=note),
                                                                 folder / "figure6_path", formats=("png",))]
    if 0 in which:
        scenario_form, other_form, other_key = derivative
        proposed, other = load("proposed"), load(other_key)
        if proposed is not None and other is not None:
            fig = plots.figure_derivative_check({scenario_form: proposed, other_form: other}, note=note)
            written["0"] = [p.name for p in plots.save_figure(fig, folder / "check_derivative")]
    return written



def publish(tmp: Path, out: Path, force: bool = False) -> None:
    """Move the finished folder ``tmp`` to ``out``, replacing fosmc's older output there.

    :func:`fosmc.outdir.publish`: ``out`` must be new or a folder fosmc made (never a user's),
    swapped in by two renames so a reader never sees a mixture of old and new files.
    """
    outdir.publish(tmp, out, "reproduce", force)


@dataclass
class Reproduction:
    """What :func:`reproduce` made: the folder, the analysis, and whether every run completed."""

    folder: Path
    analysis: dict
    complete: bool
    wall_time_s: float

    @property
    def failed(self) -> list[dict]:
        return self.analysis["failed"]



@dataclass(frozen=True)
class FigureJob:
    """One figure (or the animation) to draw once the runs ``after`` are saved."""

    key: str
    after: tuple
    which: tuple  # figure numbers for :func:`draw_figures`; () is the animation


def draw_job(task: tuple) -> dict[str, list[str]]:
    """Draw one :class:`FigureJob` (the function the executors run): ``(job, runs, folder, note, derivative)``."""
    job, runs, folder, note, derivative = task
    if job.which:
        return draw_figures(runs, folder, note, derivative, job.which)
    return draw_animation(runs, folder, note)


#: Stages after the simulations, as the progress callback names them.
STAGES = ("figures", "analysis", "report sections", "tables and report")


def reproduce(
    out: str | os.PathLike = "results/paper",
    *,
    scenario: str | os.PathLike = "paper",
    quick: bool = False,
    workers: int = 2,
    executor: Executor | None = None,
    integrator_final: float | None = None,
    progress: Callable[[float, float, str], None] | None = None,
    on_plan: Callable[[list[RunSpec], Scenario], None] | None = None,
    sections: Sequence[Union[str, Callable]] | None = None,
    animation: bool = True,
    force: bool = False,
    settings: Mapping[str, Any] | None = None,
) -> Reproduction:
    """Run the reproduction and write the result folder ``out`` atomically.

    Parameters
    ----------
    out : path
        Result folder (replaced as a whole at the end).
    scenario : str or path
        A shipped scenario name or a TOML file (default ``paper``).
    quick : bool
        :data:`QUICK_FINAL` horizon and fewer extras, labelled "quick" in every output.
    workers : int
        Worker processes when no ``executor`` is given (1 = in this process). The numbers do
        not depend on it. Workers are *spawned*, so a script calling this with ``workers`` > 1
        needs the usual ``if __name__ == "__main__":`` guard (the ``fosmc`` command has it).
    executor : Executor, optional
        Where the runs go (:mod:`fosmc.experiments.engine.executors`: serial, local, Dask).
    integrator_final : float, optional
        Horizon of the RK4/RK45 comparison (default: the whole horizon; quick:
        :data:`QUICK_INTEGRATOR_FINAL`, 0.5 s).
    progress : callable, optional
        ``progress(done, total, stage)``: during the runs ``done``/``total`` count control
        periods of the finished runs (so the rate gives a fair ETA) and ``stage`` reads
        "simulations k/n runs"; then ``done == total`` and ``stage`` names each of
        :data:`STAGES` as it starts.
    on_plan : callable, optional
        Called with the run list and the base scenario before the runs start.
    sections : sequence, optional
        Report section providers (``"module:function"`` strings or callables, see
        :mod:`fosmc.experiments.reproduction.sections`); default
        :data:`fosmc.experiments.reproduction.sections.SECTIONS`.
    animation : bool
        Also write ``animation.gif`` (the robot following its reference under the proposed
        controller, :func:`fosmc.animation.animate`), linked from the report.
    force : bool
        Replace fosmc output of another kind at ``out`` (a folder fosmc did not make is
        refused whatever ``force`` says; see :mod:`fosmc.outdir`).
    settings : mapping, optional
        Dotted path -> value applied to the scenario first (``fosmc reproduce --set``).

    Returns
    -------
    Reproduction
        ``complete`` is False when any run (or report section) failed; the folder is written
        all the same.
    """
    t0 = time.perf_counter()
    out = Path(out)
    base = load_scenario(scenario)
    if settings:  # --set PATH=VALUE on the command line (a table given whole is merged into the scenario's)
        from fosmc.overrides import apply_settings

        base = apply_settings(base, dict(settings))
    overrides = {"time.final": QUICK_FINAL} if quick and base.time.final > QUICK_FINAL else {}
    if overrides:
        base = apply_overrides(base, overrides)
    specs = plan_runs(base, quick=quick, integrator_final=integrator_final)
    if on_plan is not None:
        on_plan(specs, base)
    providers = list(report_sections.SECTIONS if sections is None else sections)
    outdir.check(out, "reproduce", force)  # before the runs: a folder fosmc must not replace is refused at once
    # The hidden sibling with the user's umask (not mkdtemp's 0700), absolute: the sections
    # and the workers get one name for it whatever the working directory.
    tmp = Path(os.path.abspath(outdir.staging(out, "reproduce", force)))
    total_cost = [1.0]

    def stage(name: str) -> None:
        if progress is not None:
            progress(total_cost[0], total_cost[0], name)

    def run_progress(done: float, total: float, name: str) -> None:
        total_cost[0] = total
        if progress is not None:
            progress(done, total, name)

    try:
        phases: dict[str, float] = {}
        mark = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal mark
            now = time.perf_counter()
            phases[name] = phases.get(name, 0.0) + now - mark
            mark = now

        initial = base.controller.derivative.initial
        other_key = next((sp.key for sp in specs if sp.group == "derivative"), None)
        derivative = (form_name(initial), form_name(other_initial(initial)), other_key)
        note = f"QUICK: {base.time.final:g} s horizon" if quick else None
        runs_folder = tmp / "runs"
        # One job per figure. While the runs go, this process draws a job whose runs are saved
        # (one per finished run, so it keeps up with the workers); what is left when the runs
        # are done is drawn on the executor's workers in parallel.
        jobs = [FigureJob(f"figure{n}", tuple(MAIN_CONTROLLERS), (n,)) for n in (5, 1, 2, 3, 4, 6)]
        if other_key is not None:
            jobs.append(FigureJob("figure0", ("proposed", other_key), (0,)))
        if animation:
            jobs.append(FigureJob("animation", ("proposed",), ()))
        figures: dict[str, list[str]] = {}
        pending = list(jobs)
        finished: set[str] = set()
        figure_time = [0.0]
        job_args = (str(runs_folder), str(tmp), note, derivative)

        def on_done(spec: RunSpec, outcome: RunOutcome) -> None:
            finished.add(spec.key)
            if len(finished) == len(specs):
                return  # the rest goes to the workers, in parallel
            job = next((j for j in pending if set(j.after) <= finished), None)
            if job is not None:
                start = time.perf_counter()
                pending.remove(job)
                figures.update(draw_job((job, *job_args)))
                figure_time[0] += time.perf_counter() - start

        needed = tuple(dict.fromkeys(k for j in jobs for k in j.after))
        if executor is None:
            executor = SerialExecutor() if workers == 1 else LocalExecutor(workers=min(int(workers), len(specs)))
        # One executor for every phase: the sections' runs go to the workers the runs warmed.
        with executor:
            outcomes = run_all(specs, base, runs_folder, executor=executor, enter=False, progress=run_progress,
                               on_done=on_done, needed=needed)
            lap("simulations and figures")
            stage("figures")
            drawn = executor.map_unordered(draw_job, [(j, *job_args) for j in pending], keys=[j.key for j in pending])
            try:
                for _, made in drawn:
                    figures.update(made)
            finally:
                drawn.close()
            figures = dict(sorted(figures.items()))
            lap("figures after the runs")
            stage("analysis")
            results = {k: Result.load(runs_folder / k) for k, o in outcomes.items() if o.path is not None}
            analysis = analyse(specs, base, results, outcomes, quick=quick, source=str(scenario),
                               scenario_text=scenario_text(scenario), overrides=overrides)
            lap("analysis")
            analysis["figures"] = figures
            analysis["set_overrides"] = dict(settings or {})  # the --set PATH=VALUE it ran with
            if providers:
                stage("report sections")
                context = report_sections.ReportContext(folder=tmp, scenario=base, quick=quick, workers=int(workers),
                                                        analysis=analysis, runs=runs_folder,
                                                        source=str(scenario), executor=executor)
                # The bar stays full (the runs are done); its text names the sections still running.
                analysis["sections"] = report_sections.run_sections(providers, context,
                                                                    progress=lambda done, total, text: stage(text))
                lap("report sections")
            else:
                analysis["sections"] = []
        # A verdict for which the sections give a distribution comes from the distribution;
        # Table 1's run is then one draw of it (paper_claims.merge_distribution).
        over = next((sec["data"]["claims_over_draws"] for sec in analysis["sections"]
                     if not sec["error"] and (sec.get("data") or {}).get("claims_over_draws", {}).get("scenario")
                     == base.name), None)
        analysis["claims"] = merge_distribution(analysis["claims"], over)
        failed_sections = [s for s in analysis["sections"] if s["error"]]
        if failed_sections:
            analysis["complete"] = False
            analysis["failed"] += [{"key": f"section {s['provider']}", "message": s["error"].splitlines()[0]}
                                   for s in failed_sections]
        stage("tables and report")
        analysis["timing"] = {"workers": executor.workers, "executor": executor.name,
                              "cpu_count": os.cpu_count(), "phases_s": phases, "figures_s": figure_time[0]}
        atomic_write_text(tmp / "scenario.toml", base.to_toml())
        write_tables(tmp, analysis)
        from fosmc.experiments.reproduction.report import write_report

        analysis["timing"]["total_s"] = time.perf_counter() - t0
        write_report(tmp, analysis)
        publish(tmp, out, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Reproduction(out, analysis, bool(analysis["complete"]), time.perf_counter() - t0)


def draw_animation(runs: str | os.PathLike, folder: str | os.PathLike, note: str | None) -> dict[str, list[str]]:
    """``animation.gif``: the proposed run (saved under ``runs``) seen from above; ``{"animation": [name]}``."""
    from fosmc.animation import animate

    runs, folder = Path(runs), Path(folder)
    if not (runs / "proposed.json").is_file():
        return {}
    res = Result.load(runs / "proposed")
    if not res.success[0]:
        return {}
    # Quick at real time (3 s: 31 frames), the full horizon at 4× (20 s: 51 frames).
    speed = 1.0 if res.t[-1] - res.t[0] <= 5.0 else 4.0
    path = animate(res, folder / "animation.gif", speed=speed,
                   title="Proposed controller, top view at true scale" + (f" [{note}]" if note else ""))
    return {"animation": [Path(path).name]}
