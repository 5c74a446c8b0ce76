"""Report sections: an offloaded section runs on a worker of the shared executor, beside the others."""

import os
from pathlib import Path

from fosmc.config import load_scenario
from fosmc.experiments.executors import LocalExecutor, SerialExecutor
from fosmc.experiments.sections import ReportContext, offloaded, run_sections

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
    assert got[2]["error"].startswith("RuntimeError: no luck")
    alone = run_sections(providers[:1], _context(tmp_path, SerialExecutor()))  # one worker: run here
    assert int((tmp_path / "away.txt").read_text()) == os.getpid()
    assert alone[0]["markdown"].startswith("## Away\n\nquick = True, executor = <")
