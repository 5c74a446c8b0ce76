"""The ``fosmc`` command line: simulate, list controllers, reproduce the paper, scale out."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import Annotated, List, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from fosmc._version import __version__

def _plain_flags(params):
    """``params`` with no ``<bool>`` type shown beside a flag in ``--help`` (a flag takes no value)."""
    for param in params:
        if getattr(param, "is_flag", False) and getattr(param, "metavar", None) is None:
            param.metavar = ""
    return params


class _Command(typer.core.TyperCommand):
    """A command whose help is printed as written: "[uncertainty]" is not Rich markup, a flag has no metavar."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.help:
            self.help = escape(self.help)
        for param in self.params:
            if getattr(param, "help", None):
                param.help = escape(param.help)

    def get_params(self, ctx):
        return _plain_flags(super().get_params(ctx))

    def invoke(self, ctx):
        # A command that does not say what an interrupt left behind still says it was interrupted
        # (typer would exit 130 silently); the long commands print their own line and exit 130 themselves.
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            interrupted("interrupted")


class _Group(typer.core.TyperGroup):
    """:class:`_Command` for a group of commands."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.help:
            self.help = escape(self.help)

    def get_params(self, ctx):
        return _plain_flags(super().get_params(ctx))


app = typer.Typer(
    cls=_Group,
    name="fosmc",
    help="Fractional-order sliding mode control of nonholonomic mobile robots "
    "(Kumar & Chaudhary, MMC 5(1), 2025).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Emoji codes off and markup escaped: a scenario named "a:b:3" or "[/x]" is printed as written.
console = Console(stderr=True, emoji=False, highlight=False, soft_wrap=True)


def _stdout() -> Console:
    """A console on stdout (made per call: the test runner swaps sys.stdout)."""
    return Console(emoji=False, highlight=False)


def esc(value) -> str:
    """``str(value)`` with Rich markup escaped: for every user-written string printed through Rich."""
    return escape(str(value))


def say(text: str) -> None:
    """Print plain text (no markup, no emoji codes) on stderr."""
    console.print(Text(str(text)))


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"fosmc {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Show the version and exit."
    ),
) -> None:
    """Fractional-order sliding mode control of nonholonomic mobile robots."""


_told = {"interrupt": False}


def interrupted(message: str) -> None:
    """Say ``message`` (what an interrupt left behind) on one line and exit 130."""
    _told["interrupt"] = True
    say(message)
    raise typer.Exit(130)


def interrupt_reported() -> bool:
    """Whether this process has printed its line about an interrupt (fosmc.__main__ prints one otherwise)."""
    return _told["interrupt"]


def fail(message: str, code: int = 2) -> None:
    """Print one error message and exit with ``code`` (2: bad input, 1: a run failed, 130: interrupted).

    The message is printed as plain text: nothing in it (a path, a name, a value the user
    wrote) is read as Rich markup or an emoji code. Every command reports bad input this way:
    exit 2, one message naming the field or path, no traceback.
    """
    _told["interrupt"] = _told["interrupt"] or code == 130
    console.print(Text("error: ", style="bold red") + Text(str(message)))
    raise typer.Exit(code)


def _load(scenario: str):
    from fosmc.config import ScenarioError, load_scenario

    try:
        return load_scenario(scenario)
    except ScenarioError as exc:
        fail(str(exc))


def _working(text: str, quiet: bool = False):
    """A spinner saying ``text`` on stderr while a phase without countable steps runs (:func:`fosmc.progress.status`)."""
    from fosmc.progress import status

    return status(console, text, quiet=quiet)


def _compile_aware(advance, cold: bool):
    """``advance`` of a progress bar that says the kernels are compiling until the first piece of work is done."""
    from fosmc.progress import COMPILING

    first: list = []

    def progress(done, total, stage=""):
        if not first:
            first.append(done)
        advance(done, total, f"{COMPILING}, then {stage}" if cold and done == first[0] else stage)

    return progress


#: ``--quiet`` of the long commands: no progress bar (it is off anyway when stderr is not a terminal).
_Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar on stderr (none is drawn when stderr "
                                      "is not a terminal either).")]


def progress_bar():
    """A rich progress bar with ETA, quiet when the output is not a terminal."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        disable=not console.is_terminal,
    )


@app.command("controllers")
def list_controllers() -> None:
    """List the registered controllers, one line each."""
    from fosmc.controllers import CONTROLLERS

    table = Table(show_header=True, header_style="bold")
    table.add_column("name")
    table.add_column("what it is")
    for name, spec in CONTROLLERS.items():
        table.add_row(esc(name), esc(spec.summary))
    _stdout().print(table)


# ============================================================================ scenarios: list, show, --set
scenarios_app = typer.Typer(help="List the shipped scenarios; `fosmc scenarios show NAME` prints one.",
                            no_args_is_help=False, cls=_Group)
app.add_typer(scenarios_app, name="scenarios")


@scenarios_app.callback(invoke_without_command=True)
def list_scenarios(ctx: typer.Context) -> None:
    """List the scenarios shipped with the package (usable by name); `show NAME` prints one."""
    if ctx.invoked_subcommand is not None:
        return
    _print_scenarios()


def _print_scenarios() -> None:
    from fosmc.config import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        typer.echo(f"{name:12s} {load_scenario(name).description}")


@scenarios_app.command("list")
def list_scenarios_command() -> None:
    """List the scenarios shipped with the package, one line each (as `fosmc scenarios` does)."""
    _print_scenarios()


@scenarios_app.command("show")
def show_scenario(
    name: str = typer.Argument(..., help="Name of a shipped scenario (see `fosmc scenarios`)."),
    resolved: bool = typer.Option(False, "--resolved", help="Print every field, defaults filled in, "
                                  "as validated (no comments) instead of the file as shipped."),
    sets: Optional[List[str]] = typer.Option(None, "--set", help="PATH=VALUE applied before printing "
                                             "(implies --resolved; repeatable)."),
) -> None:
    """Print the TOML of a shipped scenario with its comments: copy it, edit it, pass the file."""
    from fosmc.config import ScenarioError
    from fosmc.overrides import copy_text

    try:
        text = copy_text(name)
    except ScenarioError as exc:
        fail(str(exc))
    if resolved or sets:
        text = _load_with_sets(name, sets).to_toml()
    typer.echo(text, nl=not text.endswith("\n"))


_SET_HELP = ("Override one scenario field, PATH=VALUE with VALUE a TOML value (repeatable), e.g. "
             "--set controller.alpha=0.5 --set 'controller.A=[40, 30]' --set time.integrator=rk45.")
_Sets = Annotated[Optional[List[str]], typer.Option("--set", help=_SET_HELP)]


def _load_with_sets(scenario: str, sets: Optional[List[str]]):
    """The scenario (file or shipped name) with every ``--set`` applied; exit 2 naming the path on error."""
    from fosmc.config import ScenarioError
    from fosmc.overrides import apply_sets

    scn = _load(scenario)
    try:
        return apply_sets(scn, sets or ())
    except ScenarioError as exc:
        fail(str(exc))


def _parsed_sets(sets: Optional[List[str]]) -> dict:
    """``--set`` options as a {path: value} dict (for commands that load the scenario themselves)."""
    from fosmc.config import ScenarioError
    from fosmc.overrides import parse_sets

    try:
        return parse_sets(sets or ())
    except ScenarioError as exc:
        fail(str(exc))
# ============================================================================ scenarios (end)


@app.command("tune")
def tune_command(
    scenario: str = typer.Argument(..., help="Scenario TOML file or shipped scenario name."),
    controller: Optional[List[str]] = typer.Option(
        None, "--controller", "-c", help="Controller to tune (proposed, ntsmc; kanayama_pd, backstepping, pose_fosmc on a "
                                         "plane path; repeatable). Default: every one of the scenario's task."
    ),
    budget: int = typer.Option(64, min=2, help="Candidates per round (one batched simulation)."),
    rounds: int = typer.Option(3, min=1, help="Rounds per structural option."),
    shrink: float = typer.Option(0.5, help="Box shrink factor per round, in (0, 1]."),
    seed: int = typer.Option(0, min=0, help="Seed of the Sobol scrambling."),
    digits: int = typer.Option(3, min=0, help="Significant digits of the printed gains (0: full precision)."),
    sets: _Sets = None,
    quiet: _Quiet = False,
) -> None:
    """Tune gains by the documented procedure (fosmc.experiments.tuning) and print them as TOML.

    The output is TOML a scenario file accepts as is: paste its tables into the scenario.
    """
    import math

    from fosmc import memory
    from fosmc.config import ScenarioError
    from fosmc.experiments.tuning import SEARCH_SPACES, tune
    from fosmc.overrides import tuned_toml
    from fosmc.progress import kernels_cold
    from fosmc.progress import progress_bar as bar_for

    scn = _load_with_sets(scenario, sets)
    from fosmc.registry import CONTROLLERS

    names = list(controller) if controller else [n for n in SEARCH_SPACES if CONTROLLERS[n].task == scn.reference.task]
    for name in names:
        if name not in SEARCH_SPACES:
            fail(f"`--controller` must be one of {', '.join(SEARCH_SPACES)}, got {name!r}")
    if not (math.isfinite(shrink) and 0 < shrink <= 1):
        fail(f"`--shrink` must lie in (0, 1], got {shrink!r}")
    try:  # a round is one batch of `budget` runs: refuse it before the Sobol points are even drawn
        memory.check(memory.simulation_bytes(scn.time.n_steps, budget, ("error", "tau"))
                     + budget * memory.PLAN_BYTES_PER_RUN,
                     f"a tuning round of {budget} candidates × {scn.time.n_steps + 1} samples",
                     "a smaller --budget, or a shorter `time.final`")
    except memory.MemoryRefused as exc:
        fail(str(exc))
    for name in names:
        try:
            with bar_for(console, quiet=quiet) as advance:
                result = tune(scn, name, budget=budget, rounds=rounds, shrink=shrink, seed=seed,
                              progress=say, on_progress=_compile_aware(advance, kernels_cold()))
        except (ScenarioError, ValueError) as exc:  # e.g. the tuning scenario cannot be built
            fail(str(exc))
        typer.echo(f"# {name}: J = {result.score:.6g} (start {result.initial_score:.6g}), "
                   f"{result.evaluations} simulations")
        typer.echo(tuned_toml(scn, result.best, digits=digits or None))


def _metric_units(values: dict) -> dict:
    """SI unit of each metric in ``values`` (:data:`fosmc.metrics.METRICS`, or POSE_METRICS), for metrics.json."""
    from fosmc.metrics import METRICS, POSE_METRICS

    known = {**METRICS, **POSE_METRICS}
    return {k: known[k].unit for k in values if k in known}


def metrics_record(values: dict[str, float], success: bool, message: str) -> dict:
    """One controller's entry of ``metrics.json``: strict JSON, with units.

    A metric that is not a finite number is written as ``null`` with the reason in
    ``null_reason`` (``inf``: the quantity never happened within the horizon, e.g. a settling
    time; NaN: it cannot be computed, e.g. the run stopped early), so any JSON reader can
    load the file (``NaN`` and ``Infinity`` are not JSON).
    """
    import math

    out: dict = {}
    reasons: dict[str, str] = {}
    for key, value in values.items():
        value = float(value)
        if math.isfinite(value):
            out[key] = value
            continue
        out[key] = None
        if math.isinf(value) and value > 0:
            reasons[key] = "+inf: never happened within the horizon (e.g. never settled)"
        elif math.isinf(value):
            reasons[key] = "-inf"
        else:
            reasons[key] = "not computed: the run did not reach the final time" if not success else "not computed (NaN)"
    out["success"] = bool(success)
    out["message"] = str(message)
    out["null_reason"] = reasons
    out["units"] = _metric_units(values)
    return out


def _with_plant(scn, plant: Optional[str]):
    """The scenario with ``plant.kind`` set from ``--plant`` (checked like any scenario field)."""
    if plant is None:
        return scn
    from fosmc.config import ScenarioError

    if plant not in ("model", "mujoco"):
        fail(f"`--plant` must be 'model' or 'mujoco', got {plant!r}")
    try:
        return scn.replace({"plant.kind": plant})
    except ScenarioError as exc:  # e.g. a plant.timestep only the MuJoCo plant bounds
        fail(f"{exc} (with --plant {plant})")


def _say_mujoco_cost(scn, n_controllers: int) -> None:
    """Say, before starting, how long the MuJoCo plant will take when that is long (a timing run here)."""
    from fosmc.plants.mujoco import estimate_seconds
    from fosmc.problem import Problem

    try:
        with _working("timing the MuJoCo plant"):
            seconds, steps = estimate_seconds(Problem.from_scenarios([scn]))
    except ValueError as exc:  # e.g. a plant.timestep that does not divide time.step
        fail(str(exc))
    seconds *= n_controllers
    if seconds > 30.0:
        say(f"note: the MuJoCo plant takes {steps:.3g} engine steps per controller (time.final / plant.timestep = "
            f"{scn.time.final:g} / {scn.plant.timestep:g} s, and settling): at least {_duration(seconds)} for "
            f"{n_controllers} controller(s) on this machine (timed just now). Ctrl-C stops it; a larger "
            "`plant.timestep` is faster")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def short(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters (a user's name in a title or a table stays one short line)."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


@app.command("simulate")
def simulate_command(
    scenario: str = typer.Argument(..., help="Scenario TOML file, or the name of a shipped scenario (e.g. paper)."),
    controller: Optional[List[str]] = typer.Option(
        None, "--controller", "-c", help="Controller to run (repeatable); default: the scenario's `controllers`."
    ),
    out: Path = typer.Option(Path("results/simulate"), "--out", "-o",
                             help="Output folder: new, or one fosmc made (replaced as a whole at the end)."),
    plot: bool = typer.Option(True, "--plot/--no-plot", help="Write a quick-look figure."),
    force: bool = typer.Option(False, "--force", help="Replace fosmc output of another kind at --out (never a folder "
                               "fosmc did not make)."),
    plant: Optional[str] = typer.Option(
        None, "--plant", help="model (fosmc's plant) or mujoco (the robot on MuJoCo); default: the scenario's `plant.kind`."
    ),
    sets: _Sets = None,
) -> None:
    """Simulate a scenario: writes each result (.npz + .json), metrics.json and quicklook.png."""
    import shutil

    from fosmc import outdir
    from fosmc.controllers import CONTROLLERS
    from fosmc.memory import MemoryRefused
    from fosmc.metrics import summary
    from fosmc.result import atomic_write_text
    from fosmc.simulation import simulate

    from fosmc.progress import COMPILING, kernels_cold

    scn = _with_plant(_load_with_sets(scenario, sets), plant)
    names = list(controller) if controller else list(scn.controllers)
    for name in names:
        if name not in CONTROLLERS:
            fail(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    try:
        outdir.check(out, "simulate", force)  # refused at once if --out is not ours to write
    except outdir.OutputFolderError as exc:
        fail(str(exc))
    if scn.plant.kind == "mujoco":
        _say_mujoco_cost(scn, len(names))
    overrides = _parsed_sets(sets) | ({"plant.kind": plant} if plant is not None else {})
    try:
        tmp = outdir.staging(out, "simulate", force)
    except outdir.OutputFolderError as exc:
        fail(str(exc))
    results, metrics = {}, {}
    cold = scn.plant.kind == "model" and kernels_cold()
    try:
        with progress_bar() as bar:
            for name in names:
                label = f"{name:18s}"
                task = bar.add_task(f"{label} {COMPILING}" if cold else label, total=scn.time.n_steps)
                try:
                    res = simulate(scn, name, progress=lambda done, total: bar.update(
                        task, completed=done, description=label))
                except (MemoryRefused, ValueError) as exc:
                    fail(str(exc))
                cold = False
                res.metadata["overrides"] = overrides  # the --set PATH=VALUE it ran with
                results[name] = res
                metrics[name] = metrics_record({k: float(v[0]) for k, v in summary(res).items()},
                                               bool(res.success[0]), res.message[0]) | {"overrides": overrides}
                res.save(tmp / name)
        atomic_write_text(tmp / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False, ensure_ascii=False))
        if plot:
            from fosmc.plots import quicklook, save_figure
            from fosmc.pose_plots import quicklook_pose

            with _working("drawing quicklook.png"):
                if scn.reference.task == "pose":
                    fig = quicklook_pose(results, title=f"{short(scn.name)}: quick look, {scn.time.final:g} s "
                                         "(the path, position and heading errors)")
                else:
                    fig = quicklook(results, title=f"{short(scn.name)}: quick look, {scn.time.final:g} s "
                                    "(errors, tracking, wheel torques, path)")
                save_figure(fig, tmp / "quicklook", formats=("png",))
        outdir.publish(tmp, out, "simulate", force)
    except outdir.OutputFolderError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(f"interrupted: nothing written; {out}/ is as it was")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    shown = lambda v, f: "—" if v is None else format(v, f)  # noqa: E731
    if scn.reference.task == "pose":
        from fosmc.metrics import DEFAULT_POSE_SETTLE

        settle = min(DEFAULT_POSE_SETTLE, 0.5 * scn.time.final)
        table = Table(title=f"{esc(scn.name)}: position and heading error after {settle:g} s, torque and grip",
                      header_style="bold")
        for col in ("controller", "RMS ‖p_d − p‖ (m)", "max ‖p_d − p‖ (m)", "RMS e_θ (rad)", "peak |τ| (N·m)",
                    "peak grip", "status"):
            table.add_column(col)
        for name, m in metrics.items():
            table.add_row(esc(name), shown(m["rms_position"], ".4g"), shown(m["max_position"], ".4g"),
                          shown(m["rms_heading"], ".4g"), shown(m["peak_torque"], ".3g"),
                          shown(m.get("peak_grip"), ".3g"), "ok" if m["success"] else esc(m["message"]))
    else:
        table = Table(title=f"{esc(scn.name)}: L² norm (5.1) and torque", header_style="bold")
        for col in ("controller", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "peak |τ| (N·m)", "status"):
            table.add_column(col)
        for name, m in metrics.items():
            table.add_row(esc(name), shown(m["l2_y"], ".4g"), shown(m["l2_theta"], ".4g"),
                          shown(m["peak_torque"], ".3g"), "ok" if m["success"] else esc(m["message"]))
    _stdout().print(table)
    say(f"wrote {out}/")
    if not all(m["success"] for m in metrics.values()):
        raise typer.Exit(1)


# ============================================================================ animate
@app.command("animate")
def animate_command(
    result: Path = typer.Argument(..., help="A saved result: PATH, PATH.npz or PATH.json (e.g. results/simulate/proposed)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output file, .gif or .mp4 (default RESULT.gif)."),
    run: int = typer.Option(0, "--run", min=0, help="Which run of a batched result."),
    fps: float = typer.Option(10.0, "--fps", min=0.1, help="Frames per second of the file."),
    speed: float = typer.Option(1.0, "--speed", min=0.01, help="Simulated seconds per second of the file."),
) -> None:
    """Animate a saved run: the robot from above with its footprint (chassis, wheels, heading) following its reference."""
    from fosmc.animation import animate
    from fosmc.result import Result

    stem = result.with_suffix("") if result.suffix in (".npz", ".json") else result
    if not (stem.with_suffix(".npz").is_file() and stem.with_suffix(".json").is_file()):
        fail(f"`RESULT` must name a saved result (both {stem}.npz and {stem}.json), got {str(result)!r}")
    res = Result.load(stem)
    if run >= res.batch_size:
        fail(f"`--run` must be below the result's {res.batch_size} run(s), got {run}")
    target = out if out is not None else stem.with_suffix(".gif")
    if target.suffix.lower() not in (".gif", ".mp4"):
        fail(f"`--out` must end in .gif or .mp4, got {str(target)!r}")
    with _one_file(target) as scratch:
        with _working(f"animating {res.controller} ({res.t[-1]:g} s at {fps:g} frames/s)"):
            try:
                animate(res, scratch, run=run, fps=fps, speed=speed)
            except ValueError as exc:
                fail(str(exc))
    say(f"wrote {target}")


def _refuse_unless_ours(target: Path) -> None:
    """Refuse ``target`` if it exists and its folder's manifest does not prove fosmc wrote it (fosmc.outdir)."""
    import os

    from fosmc.outdir import Ledger, read_marker

    if not os.path.lexists(target):
        return
    if target.is_dir() or target.is_symlink() or read_marker(target.parent) is None:
        fail(f"`--out` {target} already exists outside a folder fosmc made; fosmc never overwrites your files. "
             "Choose another --out")
    if not Ledger(target.parent).owns(target.name):
        fail(f"`--out` {target} already exists and is not a file fosmc wrote (or it changed since); fosmc never "
             "overwrites your files. Choose another --out")


@contextlib.contextmanager
def _one_file(target: Path):
    """Write the single output file ``target``: yields a scratch path beside it to write, then moves it into place.

    ``target`` may replace only a file its folder's manifest proves fosmc wrote; in a folder fosmc
    made, the new file is recorded there (so a later command may replace it). The scratch folder
    ends in :data:`fosmc.outdir.LEFTOVER_SUFFIX` and is removed whatever happens.
    """
    import os
    import shutil
    import tempfile

    from fosmc.outdir import LEFTOVER_SUFFIX, Ledger, OutputFolderError, read_marker

    _refuse_unless_ours(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=f".{target.stem}.", suffix=LEFTOVER_SUFFIX, dir=target.parent))
    except OSError as exc:
        fail(f"`--out` {target}: cannot write there: {exc.strerror or exc}")
    try:
        yield scratch / target.name
        _refuse_unless_ours(target)  # again: the target may have appeared meanwhile
        if read_marker(target.parent) is not None:
            Ledger(target.parent).move_in(scratch / target.name, target.name)
        else:
            os.replace(scratch / target.name, target)
    except OutputFolderError as exc:
        fail(str(exc))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# ============================================================================ plot (fosmc.replot)
@app.command("plot")
def plot_command(
    results: List[Path] = typer.Argument(..., help="Saved results (PATH, PATH.npz or PATH.json) or the folders of "
                                         "simulate, reproduce, montecarlo/sweep (--save-series); overlaid."),
    series: Optional[List[str]] = typer.Option(None, "--series", "-s", help="Series to draw (repeatable), e.g. error, "
                                               "tau, path (x–y), r, u, x; default: error, tau, path."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write FILE.png or FILE.pdf (default: on screen)."),
    run: Optional[int] = typer.Option(None, "--run", min=0, help="Only the runs with this index."),
) -> None:
    """Re-plot saved runs: errors, torques, the x–y path or chosen series, one colour per controller."""
    from fosmc.replot import ReplotError, replot

    try:
        if out is None:
            replot(results, None, series=series, run=run)
            return
        if out.suffix.lower() not in (".png", ".pdf"):
            raise ReplotError(f"`--out` must end in .png or .pdf, got {str(out)!r}")
        with _one_file(out) as scratch:
            replot(results, scratch, series=series, run=run)
    except ReplotError as exc:
        fail(str(exc))
    say(f"wrote {out}")


# ============================================================================ reproduce (begin)
# The paper's Table 1 and Figures 1–5: fosmc.experiments.reproduction.reproduce and fosmc.experiments.reproduction.report.
@app.command("reproduce")
def reproduce_command(
    out: Path = typer.Option(Path("results/paper"), "--out", "-o",
                             help="Result folder: new, or one fosmc made (replaced as a whole at the end)."),
    quick: bool = typer.Option(False, "--quick", help="A short horizon and fewer checks (≤ 10 s), labelled QUICK everywhere."),
    scenario: str = typer.Option("paper", "--scenario", "-s", help="Scenario TOML file or shipped name."),
    workers: int = typer.Option(2, "--workers", "-j", min=1, help="Worker processes (the numbers do not depend on it)."),
    animation: bool = typer.Option(True, "--animation/--no-animation", help="Write animation.gif (the robot from above)."),
    quiet: _Quiet = False,
    force: bool = typer.Option(False, "--force", help="Replace fosmc output of another kind at --out (never a folder "
                               "fosmc did not make)."),
    sets: _Sets = None,
) -> None:
    """Reproduce the paper's Table 1 and Figures 1–5, with a report that tests its claims.

    Writes table1.md/.csv/.json, figure1–5.png/.pdf, report.md, a self-contained report.html,
    report.json, scenario.toml and runs/ (the saved series). Exit code 1 if any run failed
    (the folder is still written, marked incomplete), 2 for a bad scenario, 130 if interrupted
    (Ctrl-C or SIGTERM: nothing written, the old folder kept).
    """
    import signal
    import threading

    from fosmc.config import ScenarioError
    from fosmc.experiments.reproduction.reproduce import reproduce
    from fosmc.memory import MemoryRefused
    from fosmc.outdir import OutputFolderError
    from fosmc.progress import kernels_cold
    from fosmc.progress import progress_bar as bar_for

    def terminated(signum, frame):  # SIGTERM cleans up like Ctrl-C: no half-written folder stays
        raise KeyboardInterrupt

    in_main_thread = threading.current_thread() is threading.main_thread()
    settings = _parsed_sets(sets)
    previous = signal.signal(signal.SIGTERM, terminated) if in_main_thread else None
    try:
        with bar_for(console, quiet=quiet) as advance:
            rep = reproduce(out, scenario=scenario, quick=quick, workers=workers,
                            progress=_compile_aware(advance, kernels_cold()),
                            animation=animation, force=force, **({"settings": settings} if settings else {}))
    except (ScenarioError, OutputFolderError, MemoryRefused) as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(f"interrupted: nothing written; {out}/ is as it was")
    except ValueError as exc:  # a scenario the reproduction cannot use (e.g. time.integrator = "rk45")
        fail(str(exc))
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
    _print_reproduction(rep, quick)


def _print_reproduction(rep, quick: bool) -> None:
    """Table 1 and the verdicts on stdout; the folder and any failure on stderr (exit 1)."""
    from fosmc.experiments.reproduction.reproduce import PAPER_LABELS
    from fosmc.render import num  # NaN (a failed run) → "—", as in the report

    a = rep.analysis
    title = "Table 1: L² norm (5.1), ours beside the paper" + (" [QUICK: not the paper's horizon]" if quick else "")
    table = Table(title=title, header_style="bold")
    for col in ("controller", "L²[χ̄₁] (m)", "paper", "L²[χ̄₂] (rad)", "paper", "peak |τ| (N·m)", "status"):
        table.add_column(col)
    for row in a["table1"]:
        table.add_row(PAPER_LABELS[row["key"]], num(row["l2_y"]), num(row["paper_l2_y"]),
                      num(row["l2_theta"]), num(row["paper_l2_theta"]), num(row["peak_torque"], 3),
                      "ok" if row["success"] else "FAILED")
    _stdout().print(table)
    for claim in a["claims"]:  # the verdict's basis beside it: the Monte Carlo draws where they exist
        basis = claim.get("basis", "the Monte Carlo draws") if claim.get("distribution") else "one run per controller"
        _stdout().print(Text(f"({claim['id']}) {claim['verdict']:>13s}  {claim['claim']}  [{basis}]"))
    say(f"wrote {rep.folder}/ (report.html, report.md, table1.*, figure1–5) in {rep.wall_time_s:.1f} s")
    if not rep.complete:
        lines = "; ".join(f"{f['key']}: {f['message']}" for f in rep.failed)
        fail(f"{len(rep.failed)} run(s) failed, the report is marked incomplete — {lines}", code=1)
# ============================================================================ reproduce (end)


# ============================================================================ scale: montecarlo, sweep
# Monte Carlo studies and parameter sweeps (fosmc.experiments.engine.study); chunked, resumable,
# local processes by default or Dask. Everything of this section lives between these rules.
_EXECUTOR_HELP = "Where chunks run: serial (this process), local (processes; default), threads (this process) or dask."


def _study_executor(executor: Optional[str], workers: Optional[int], scheduler: Optional[str],
                    dask_workers: Optional[int]):
    from fosmc.experiments.engine.executors import EXECUTORS, make_executor

    if executor is not None and executor not in EXECUTORS:
        fail(f"`--executor` must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if scheduler is not None and dask_workers is not None:
        fail("give either `--scheduler` (an existing Dask cluster) or `--dask-workers` (a local one), not both")
    if scheduler is not None or dask_workers is not None:
        if executor not in (None, "dask"):
            fail(f"`--scheduler` / `--dask-workers` need the dask executor, got `--executor {executor}`")
        if workers is not None:
            fail("`--workers` is for the local executor; size a local Dask cluster with `--dask-workers`")
        executor = "dask"
    name = executor or "local"
    for option, value in (("--workers", workers), ("--dask-workers", dask_workers)):
        if value is not None and value < 1:
            fail(f"`{option}` must be >= 1, got {value}")
    if name == "serial" and workers not in (None, 1):
        fail("the serial executor runs one chunk at a time; drop `--workers` or use `--executor local`")
    try:
        return make_executor(name, workers=dask_workers if dask_workers is not None else workers, scheduler=scheduler)
    except ValueError as exc:
        fail(str(exc))


def _run_study_command(study_kwargs: dict, scenario: str, grid: list[str], out: Optional[Path], default_out: str,
                       chunk_size: Optional[int], executor, force: bool, plot: bool, quiet: bool = False,
                       sets: Optional[List[str]] = None) -> None:
    from concurrent.futures.process import BrokenProcessPool

    import re

    from fosmc import outdir
    from fosmc.config import ScenarioError
    from fosmc.experiments.engine.executors import ExecutorError
    from fosmc.experiments.engine.study import ChunkError, Study, StudyInterrupted, command_line, plan_study, run_study
    from fosmc.experiments.engine.sweep import parse_grid
    from fosmc.memory import MemoryRefused

    scn = _load_with_sets(scenario, sets)
    if chunk_size is not None and chunk_size < 1:
        fail(f"`--chunk-size` must be >= 1, got {chunk_size}")
    try:
        axes = tuple(parse_grid(spec, scn) for spec in grid)
        study = Study(scenario=scn, grid=axes, **study_kwargs)
    except (ScenarioError, ValueError) as exc:
        fail(str(exc))
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", scn.name).strip("._") or "scenario"  # a name is not a path
    folder = out if out is not None else Path("results") / f"{default_out}-{safe}"
    try:
        outdir.check(folder, "study", force)  # a folder fosmc must not write is refused before planning
        plan = plan_study(study)  # every run validated before anything runs (refused first if it cannot fit)
    except (ScenarioError, ValueError, outdir.OutputFolderError) as exc:  # MemoryRefused is a ValueError
        fail(str(exc))
    if study.kind == "montecarlo" and scn.uncertainty is None:
        say(f"note: scenario {scn.name!r} has no [uncertainty] table; the runs differ only in their seeds "
            "(disturbance and sensor noise)")
    n_points = len({r.point for r in plan.runs})
    what = (f"{study.runs} runs" if study.kind == "montecarlo" else f"{n_points} grid points × {max(study.runs, 1)} run(s)")
    say(f"{study.kind} of {scn.name!r}: {what} × {len(study.controllers)} controller(s) "
        f"= {plan.n_tasks} simulations on {executor.name} → {folder}/")
    from fosmc.experiments.engine.reuse import describe as describe_reuse

    for line in describe_reuse(plan):  # controllers the swept fields cannot affect run once per group
        say(f"  {line}")
    try:
        from fosmc.progress import progress_bar as bar_for

        from fosmc.progress import kernels_cold

        with bar_for(console, quiet=quiet, units="simulations") as advance:
            told = _compile_aware(advance, kernels_cold())
            result = run_study(study, folder, executor, chunk_size=chunk_size, force=force, plot=plot,
                               command=command_line(), plan=plan, on_note=lambda text: say(f"note: {text}"),
                               progress=lambda done, total: told(done, total, f"{study.kind}: simulations"),
                               overrides=_parsed_sets(sets))
    except StudyInterrupted as exc:
        fail(str(exc), code=130)
    except (outdir.OutputFolderError, MemoryRefused) as exc:  # StudyFolderError, StudyLocked are OutputFolderErrors
        fail(str(exc))
    except ChunkError as exc:
        fail(str(exc), code=1)
    except ExecutorError as exc:
        fail(str(exc), code=1)
    except BrokenProcessPool as exc:
        fail(f"a worker process died ({exc}); out of memory? Finished chunks are saved in {folder}: rerun with a "
             "smaller --chunk-size or fewer --workers to resume", code=1)
    if result.resumed:
        say(f"resumed: {result.runs_skipped} of {plan.n_tasks} simulations were already saved")
    _print_study_table(result)
    say(f"wrote {folder}/ (runs.csv, summary.md, summary.csv{', figures/' if plot else ''})")


def _print_study_table(result) -> None:
    import numpy as np

    from fosmc.experiments.engine.summary import group_columns, groups, headline_channels

    study = result.plan.study
    columns = group_columns(result.plan)
    several = max(study.runs, 1) > 1
    pose = study.scenario.reference.task == "pose"
    what = "RMS errors after the transient" if pose else "L² (5.1)"
    table = Table(title=f"{esc(study.scenario.name)}: {study.kind}, {what} over successful runs", header_style="bold")
    labels = ("RMS ‖e_p‖ (m)", "RMS e_θ (rad)") if pose else ("L²y (m)", "L²Θ (rad)")
    stats = [labels[0].replace(" (", " mean ("), "p95", labels[1].replace(" (", " mean ("), "p95"] if several \
        else list(labels)
    for col in columns + ["runs", "failed"] + stats:
        table.add_column(esc(col.removeprefix("grid.")))
    for head, part in groups(result.table, result.plan):
        ok = part["success"].to_numpy(dtype=bool)
        cells = []
        for metric, _ in headline_channels(study.scenario):
            v = part[metric].to_numpy(dtype=float)[ok] if metric in part else np.array([])
            v = v[np.isfinite(v)]
            values = [v.mean(), np.quantile(v, 0.95)] if v.size else [None, None]
            cells += ["—" if x is None else f"{x:.4g}" for x in (values if several else values[:1])]
        table.add_row(*[esc(head[c]) for c in columns], str(len(part)), str(int((~ok).sum())), *cells)
    _stdout().print(table)


_SCENARIO_ARG = "Scenario TOML file, or the name of a shipped scenario (e.g. paper)."
_CONTROLLER_HELP = "Controller to run (repeatable); default: the scenario's `controllers`."
_CHUNK_HELP = "Runs per simulate call (default: about 2 chunks per worker, at most 500). Results do not depend on it."


# Options shared by `montecarlo` and `sweep`, declared once.
_Controllers = Annotated[Optional[List[str]], typer.Option("--controller", "-c", help=_CONTROLLER_HELP)]
_ChunkSize = Annotated[Optional[int], typer.Option("--chunk-size", help=_CHUNK_HELP)]
_Executor = Annotated[Optional[str], typer.Option("--executor", help=_EXECUTOR_HELP)]
_Workers = Annotated[Optional[int], typer.Option("--workers", "-j", help="Local worker processes (default: CPUs).")]
_Scheduler = Annotated[Optional[str], typer.Option("--scheduler", help="Run on the Dask cluster at tcp://HOST:PORT.")]
_DaskWorkers = Annotated[Optional[int], typer.Option("--dask-workers", help="Start a local Dask cluster of N workers.")]
_SaveSeries = Annotated[bool, typer.Option("--save-series", help="Keep the time series (series/*.npz).")]
_Plot = Annotated[bool, typer.Option("--plot/--no-plot", help="Write the figures.")]
_Force = Annotated[bool, typer.Option("--force", help="Discard a different study found in the output folder.")]


@app.command("montecarlo")
def montecarlo_command(
    scenario: str = typer.Argument(..., help=_SCENARIO_ARG),
    runs: int = typer.Option(100, "--runs", "-n", min=1, help="Number of Monte Carlo runs."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**63 - 1, help="Master seed (default: the scenario's `seed`)."),
    controller: _Controllers = None,
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default results/montecarlo-NAME)."),
    chunk_size: _ChunkSize = None,
    executor: _Executor = None,
    workers: _Workers = None,
    scheduler: _Scheduler = None,
    dask_workers: _DaskWorkers = None,
    save_series: _SaveSeries = False,
    plot: _Plot = True,
    force: _Force = False,
    sets: _Sets = None,
    quiet: _Quiet = False,
) -> None:
    """Monte Carlo: RUNS draws from the scenario's uncertainty table, every controller on each.

    Writes OUT/runs.csv (one row per run and controller), summary.md, summary.csv and figures/.

    Each finished chunk is saved at once; rerunning the same command resumes and skips finished runs.

    Exits 0 even when runs diverge (they are results, listed in summary.md), 130 when interrupted.
    """
    ex = _study_executor(executor, workers, scheduler, dask_workers)
    _run_study_command(dict(kind="montecarlo", controllers=tuple(controller or ()), runs=runs, seed=seed,
                            save_series=save_series), scenario, [], out, "montecarlo", chunk_size, ex, force, plot,
                       quiet, sets)


@app.command("sweep")
def sweep_command(
    scenario: str = typer.Argument(..., help=_SCENARIO_ARG),
    grid: List[str] = typer.Option(..., "--grid", "-g", help="PATH=lo:hi:n, PATH=lo:hi:n:log, PATH=a,b,c or PATH=value "
                                   "(repeatable: the Cartesian product), e.g. controller.alpha=0.1:0.9:9."),
    runs: int = typer.Option(0, "--runs", "-n", min=0, help="Monte Carlo draws per grid point (0: the scenario as written)."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**63 - 1, help="Master seed of the draws (default: the scenario's)."),
    controller: _Controllers = None,
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default results/sweep-NAME)."),
    chunk_size: _ChunkSize = None,
    executor: _Executor = None,
    workers: _Workers = None,
    scheduler: _Scheduler = None,
    dask_workers: _DaskWorkers = None,
    save_series: _SaveSeries = False,
    plot: _Plot = True,
    force: _Force = False,
    sets: _Sets = None,
    quiet: _Quiet = False,
) -> None:
    """Parameter sweep: every combination of the --grid values, each validated before anything runs.

    A grid names any scenario field by its dotted path: controller.alpha, mismatch.mass, disturbance.terms.0.amplitude.1.

    Output as for montecarlo, with the grid values as columns, per-point statistics and a line plot or heatmaps.
    """
    ex = _study_executor(executor, workers, scheduler, dask_workers)
    _run_study_command(dict(kind="sweep", controllers=tuple(controller or ()), runs=runs, seed=seed,
                            save_series=save_series), scenario, list(grid), out, "sweep", chunk_size, ex, force, plot,
                       quiet, sets)
# ============================================================================ end of scale section


# ============================================================================ tournament (issue 19)
@app.command("tournament")
def tournament_command(
    scenario: Optional[List[str]] = typer.Option(None, "--scenario", "-s", help="Scenario name or TOML with an "
                                                 "uncertainty table (repeatable). Default: paper and traction (the chart's) and "
                                                 "circle and lemniscate (full pose), or those of the named entrants' families."),
    controller: Optional[List[str]] = typer.Option(None, "--controller", "-c", help="Entrant (repeatable); default "
                                                   "every entrant of the scenario's family. The family's reference "
                                                   "(proposed; pose_fosmc on full pose) always takes part."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Study folder (default results/tournament, "
                                       "results/tournament-quick with --quick); rerun to resume."),
    quick: bool = typer.Option(False, "--quick", help="A 5 s horizon and a token budget (≤ 2 min): a smoke test."),
    trials: Optional[int] = typer.Option(None, "--trials", help="Trials per entrant and scenario (default 48; quick 8)."),
    per_round: Optional[int] = typer.Option(None, "--per-round", help="Trials proposed and simulated per batch "
                                            "(default 8; quick 4)."),
    draws: Optional[int] = typer.Option(None, "--draws", help="Training draws per trial (default 4; quick 2)."),
    holdout: Optional[int] = typer.Option(None, "--holdout", help="Held-out draws on the model (default 32; quick 8)."),
    mujoco_draws: Optional[int] = typer.Option(None, "--mujoco-draws", help="Held-out draws also scored on MuJoCo at "
                                               "μ = 0.8 (default 6; quick 2; 0: model only)."),
    seed: int = typer.Option(2025, "--seed", min=0, help="Master seed of the training draws (held-out: seed + 1)."),
    effort_weight: float = typer.Option(1.0, "--effort-weight", "-w", help="Price w of the effort Ē in "
                                        "J = L²₁ + L²₂ + 10⁻³C + wĒ."),
    executor: _Executor = None,
    workers: _Workers = None,
    scheduler: _Scheduler = None,
    dask_workers: _DaskWorkers = None,
    force: _Force = False,
    quiet: _Quiet = False,
) -> None:
    """The paper's controller against the standard methods: equal tuning budgets, scored on held-out draws.

    Every entrant (proposed, NTSMC, SMC, super-twisting, computed torque PD and PID, LQR, NMPC, adaptive NN-SMC) is tuned by Optuna TPE with the same trials × training draws, then scored on other draws, on the model and on MuJoCo.

    Writes OUT/leaderboard.csv and .parquet, rankings.csv, matched.csv, paired.csv, tuned_gains_SCENARIO.toml, figures and tournament.md.

    Rerunning the same command resumes where it stopped; exits 130 when interrupted.
    """
    from fosmc import outdir
    from fosmc.config import ScenarioError
    from fosmc.experiments.engine.executors import ExecutorError
    from fosmc.experiments.engine.study import command_line
    from fosmc.experiments.tournament import Tournament, TournamentInterrupted, command_budget, plan_counts
    from fosmc.experiments.tournament.report import run as run_tournament_command

    ex = _study_executor(executor, workers, scheduler, dask_workers)
    try:
        budget = command_budget(quick, trials=trials, per_round=per_round, draws=draws, holdout=holdout,
                                mujoco_draws=mujoco_draws)
        tour = Tournament(scenarios=tuple(scenario or ()), entrants=tuple(controller or ()), budget=budget, seed=seed,
                          effort_weight=effort_weight)
    except (ScenarioError, ValueError) as exc:
        fail(str(exc))
    folder = out if out is not None else Path("results") / ("tournament-quick" if quick else "tournament")
    try:
        outdir.check(folder, "study", force)
    except outdir.OutputFolderError as exc:
        fail(str(exc))
    entrants = sorted({c for b in tour.scenarios for c in tour.entrants_of(b)})
    say(f"tournament: {len(entrants)} entrants × {len(tour.scenarios)} scenario(s) "
        f"({', '.join(b.name for b in tour.scenarios)}), {budget.trials} trials × {budget.draws} training draws each, "
        f"scored on {budget.holdout} held-out draws ({budget.mujoco_draws} on MuJoCo); {plan_counts(tour)} chunks on "
        f"{ex.name} → {folder}/")
    try:
        from fosmc.progress import progress_bar as bar_for

        with bar_for(console, quiet=quiet, units="chunks") as advance:
            result, _, _, data = run_tournament_command(
                folder, tour, ex, force=force, command=command_line(), on_note=lambda text: say(f"note: {text}"),
                progress=lambda done, total: advance(done, total, "tournament: chunks"))
    except TournamentInterrupted as exc:
        fail(str(exc), code=130)
    except outdir.OutputFolderError as exc:  # StudyFolderError, StudyLocked
        fail(str(exc))
    except ExecutorError as exc:
        fail(str(exc), code=1)
    if result.resumed:
        say(f"resumed: {result.chunks_run} chunk(s) simulated now, the rest read from {folder}/")
    ranks = data["rankings"]
    table = Table(title=f"Ranking at equal budget (median J, w = {tour.effort_weight:g}; held-out draws)",
                  header_style="bold")
    for col in ("scenario", "plant", "rank", "controller", "median J", "95 % CI", "failures"):
        table.add_column(col)
    part = ranks[ranks["w"] == tour.effort_weight].sort_values(["scenario", "plant", "rank", "controller"])
    for _, r in part.iterrows():
        table.add_row(esc(r["scenario"]), r["plant"], str(int(r["rank"])), esc(r["controller"]), f"{r['median']:.4g}",
                      f"[{r['lo']:.3g}, {r['hi']:.3g}]", f"{100 * r['failure_rate']:.0f} %")
    _stdout().print(table)
    say(f"wrote {folder}/ (leaderboard.csv/.parquet, rankings.csv, matched.csv, paired.csv, tuned_gains_*.toml, "
        f"tournament.md, figures) in {result.wall:.0f} s")
# ============================================================================ end of tournament


# ============================================================================ regimes (issue 11)
@app.command("regimes")
def regimes_command(
    out: Path = typer.Option(Path("results/regimes"), "--out", "-o", help="Result folder (replaced as a whole at the end)."),
    scenario: Optional[List[str]] = typer.Option(None, "--scenario", "-s", help="Scenario name or TOML (repeatable: a "
                                                 "map set per scenario; the Monte Carlo claims use the first with "
                                                 "[uncertainty]). Default: paper and traction."),
    grid: int = typer.Option(7, "--grid", "-g", min=2, help="Grid points per axis of each regime map."),
    draws: int = typer.Option(200, "--draws", "-n", min=0, help="Monte Carlo draws for the claims (0: skip them)."),
    final: Optional[float] = typer.Option(None, "--final", help="Horizon in s (default: the scenario's)."),
    workers: int = typer.Option(2, "--workers", "-j", min=1, help="Worker processes (the numbers do not depend on it)."),
    force: bool = typer.Option(False, "--force", help="Replace fosmc output of another kind in OUT (never a user's folder)."),
    quiet: _Quiet = False,
) -> None:
    """Where the paper's pieces matter: regime maps, the claims over Monte Carlo draws, sensitivity.

    On a plane path (e.g. -s circle) the maps are pose_fosmc's pieces; the claims run on chart scenarios only.
    Writes regimes.md (the report section of `fosmc reproduce`), regimes.json and the figures into OUT.
    """
    from fosmc import outdir
    from fosmc.config import ScenarioError
    from fosmc.experiments.regimes.report import run as run_regimes
    from fosmc.progress import kernels_cold
    from fosmc.progress import progress_bar as bar_for

    if final is not None and not final > 0:
        fail(f"`--final` must be > 0 s, got {final!r}")
    try:
        with bar_for(console, quiet=quiet, units="studies") as advance:
            folder = run_regimes(out, scenarios=tuple(scenario or ()), grid=grid, draws=draws, final=final,
                                 workers=workers, force=force, progress=_compile_aware(advance, kernels_cold()))
    except (ScenarioError, outdir.OutputFolderError) as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(f"interrupted: nothing written; {out}/ is as it was")
    except ValueError as exc:
        fail(str(exc))
    console.print(f"wrote {folder}/ (regimes.md, regimes.json, figures)", highlight=False)
    from fosmc.config import load_scenario
    from fosmc.experiments.regimes.report import claims_note

    note = claims_note([s.name for s in map(load_scenario, scenario or ()) if s.reference.task == "pose"])
    if note:
        console.print(note.replace("`", ""), highlight=False)
# ============================================================================ end of regimes


for _typer in (app, scenarios_app):  # every command prints its help as written (see _Command)
    for _info in _typer.registered_commands:
        if _info.cls in (None, typer.core.TyperCommand):
            _info.cls = _Command
