"""Report sections: an offloaded section runs on a worker of the shared executor, beside the others."""

import os
from pathlib import Path

from fosmc.config import load_scenario
from fosmc.experiments.engine.executors import LocalExecutor, SerialExecutor
from fosmc.experiments.reproduction.sections import ReportContext, offloaded, run_sections

HERE = Path(__file__).stem  # this module, importable by the spawned workers (pytest puts tests/ on sys.path)


def away_section(context):
    """Writes the pid of the process it ran in; its markdown does not depend on it."""
    (context.folder / "away.txt").write_text(str(os.getpid()))
    return f"## Away\n\nquick = {context.quick}, executor = {context.executor}\n", [context.folder / "away.txt"]


away_section.offload = True


def broken_section(context):
    raise RuntimeError("no luck")


broken_section.offload = True


def _context(folder, executor):
    return ReportContext(folder=folder, scenario=load_scenario("paper"), quick=True, workers=2, analysis={},
                         executor=executor)


def test_offloaded_sections_run_on_a_worker_and_keep_their_order(tmp_path):
    seen = []

    def here(context):
        seen.append(context.executor)
        return "## Here\n", []

    providers = [f"{HERE}:away_section", here, f"{HERE}:broken_section"]
    assert [offloaded(p) for p in providers] == [True, False, True]
    with LocalExecutor(2) as executor:
        got = run_sections(providers, _context(tmp_path, executor))
    assert seen == [executor]  # the section run here gets the shared executor
    assert [s["provider"] for s in got] == [f"{HERE}:away_section", f"{__name__}:test_offloaded_sections_run_on_a_"
                                            "worker_and_keep_their_order.<locals>.here", f"{HERE}:broken_section"]
    assert int((tmp_path / "away.txt").read_text()) != os.getpid()
    # ... without the executor (not picklable), and the same markdown as run here.
    assert got[0]["markdown"] == "## Away\n\nquick = True, executor = None\n" and got[0]["figures"] == ["away.txt"]
    assert got[0]["data"] == {} and got[1]["data"] == {}
    assert got[2]["error"].startswith("RuntimeError: no luck")
    alone = run_sections(providers[:1], _context(tmp_path, SerialExecutor()))  # one worker: run here
    assert int((tmp_path / "away.txt").read_text()) == os.getpid()
    assert alone[0]["markdown"].startswith("## Away\n\nquick = True, executor = <")


def with_data(context):
    (context.folder / "fig.png").write_bytes(b"x")
    return "## Data\n", [context.folder / "fig.png"], {"value": float("nan"), "n": 3}


def test_a_provider_may_return_its_numbers(tmp_path, monkeypatch):
    """The third element reaches report.json (non-finite numbers as strings); a relative folder works."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    context = ReportContext(folder=Path("out"), scenario=load_scenario("paper"), quick=True, workers=1, analysis={})
    got = run_sections([with_data], context)[0]
    assert got["error"] is None and got["data"] == {"value": "NaN", "n": 3}
    # The figure, returned as out/fig.png relative to the working directory, is out/fig.png, not out/out/fig.png.
    assert got["figures"] == ["fig.png"]


def test_a_provider_returning_something_else_fails_its_section(tmp_path):
    def bad(context):
        return "## Bad\n"

    got = run_sections([bad], _context(tmp_path, SerialExecutor()))[0]
    assert got["error"].startswith("TypeError")
