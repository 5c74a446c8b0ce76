"""The ``fosmc`` command line: simulate, list controllers, reproduce the paper, scale out."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

from fosmc._version import __version__

app = typer.Typer(
    name="fosmc",
    help="Fractional-order sliding mode control of nonholonomic mobile robots "
    "(Kumar & Chaudhary, MMC 5(1), 2025).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console(stderr=True)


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


def fail(message: str, code: int = 2) -> None:
    """Print an error line and exit with ``code`` (2: bad input, 1: a run failed)."""
    console.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


def _load(scenario: str):
    from fosmc.config import ScenarioError, load_scenario

    try:
        return load_scenario(scenario)
    except ScenarioError as exc:
        fail(str(exc))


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
        table.add_row(name, spec.summary)
    Console().print(table)


@app.command("scenarios")
def list_scenarios() -> None:
    """List the scenarios shipped with the package (usable by name)."""
    from fosmc.config import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        typer.echo(f"{name:12s} {load_scenario(name).description}")


@app.command("simulate")
def simulate_command(
    scenario: str = typer.Argument(..., help="Scenario TOML file, or the name of a shipped scenario (e.g. paper)."),
    controller: Optional[List[str]] = typer.Option(
        None, "--controller", "-c", help="Controller to run (repeatable); default: the scenario's `controllers`."
    ),
    out: Path = typer.Option(Path("results/simulate"), "--out", "-o", help="Output folder."),
    plot: bool = typer.Option(True, "--plot/--no-plot", help="Write a quick-look figure."),
) -> None:
    """Simulate a scenario: writes each result (.npz + .json), metrics.json and quicklook.png."""
    from fosmc.controllers import CONTROLLERS
    from fosmc.metrics import summary
    from fosmc.result import atomic_write_text
    from fosmc.simulate import simulate

    scn = _load(scenario)
    names = list(controller) if controller else list(scn.controllers)
    for name in names:
        if name not in CONTROLLERS:
            fail(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    results, metrics = {}, {}
    with progress_bar() as bar:
        for name in names:
            task = bar.add_task(f"{name:18s}", total=scn.time.n_steps)
            try:
                res = simulate(scn, name, progress=lambda done, total: bar.update(task, completed=done))
            except ValueError as exc:
                fail(str(exc))
            results[name] = res
            metrics[name] = {k: float(v[0]) for k, v in summary(res).items()}
            metrics[name]["success"] = bool(res.success[0])
            metrics[name]["message"] = res.message[0]
            res.save(out / name)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
    if plot:
        from fosmc.plots import quicklook, save_figure

        save_figure(quicklook(results), out / "quicklook", formats=("png",))
    table = Table(title=f"{scn.name}: L² norm (5.1) and torque", header_style="bold")
    for col in ("controller", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "peak |τ| (N·m)", "status"):
        table.add_column(col)
    for name, m in metrics.items():
        table.add_row(name, f"{m['l2_y']:.4g}", f"{m['l2_theta']:.4g}", f"{m['peak_torque']:.3g}",
                      "ok" if m["success"] else m["message"])
    Console().print(table)
    console.print(f"wrote {out}/", highlight=False)
    if not all(m["success"] for m in metrics.values()):
        raise typer.Exit(1)


def run() -> None:  # pragma: no cover - console entry point wrapper
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
