"""Progress callbacks: called in order, never changing results; the bar is silent off a terminal or with --quiet."""

import io

from rich.console import Console

from fosmc.config import apply_overrides, load_scenario
from fosmc.experiments.tuning import tune
from fosmc.progress import progress_bar


def test_bar_draws_on_a_terminal_and_is_silent_otherwise():
    for terminal, quiet, drawn in ((True, False, True), (True, True, False), (False, False, False)):
        out = io.StringIO()
        console = Console(file=out, force_terminal=terminal, width=100)
        with progress_bar(console, quiet=quiet, units="runs") as advance:
            advance(0, 4, "simulations 0/4 runs")
            advance(3, 4, "simulations 3/4 runs")
            advance(4, 4, "analysis")
        text = out.getvalue()
        assert ("analysis" in text and "ETA" in text and "4/4 runs" in text) == drawn, (terminal, quiet, text)
        if not drawn:
            assert text == ""


def test_tune_reports_progress_without_changing_the_result():
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.2})
    calls = []
    quiet = tune(scn, "ntsmc", budget=4, rounds=1)
    watched = tune(scn, "ntsmc", budget=4, rounds=1, on_progress=lambda d, t, s: calls.append((d, t, s)))
    assert watched.best == quiet.best and watched.score == quiet.score
    done = [d for d, _, _ in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]
    assert calls[0][2].startswith("ntsmc: start") and "round 1/1" in calls[-1][2]


def test_a_phase_without_steps_is_said_on_a_terminal_only():
    from fosmc.progress import status

    for terminal, quiet, drawn in ((True, False, True), (True, True, False), (False, False, False)):
        out = io.StringIO()
        console = Console(file=out, force_terminal=terminal, width=100)
        with status(console, "animating proposed", quiet=quiet) as say:
            say("animating proposed: frames")
            console.file.flush()
        assert ("animating proposed" in out.getvalue()) == drawn, (terminal, quiet, out.getvalue())


def test_a_cold_kernel_cache_is_told_apart_from_a_warm_one(tmp_path, monkeypatch):
    import fosmc.kernels
    from fosmc.progress import kernels_cold

    monkeypatch.setattr(fosmc.kernels, "CACHE_DIR", str(tmp_path))
    assert kernels_cold()
    (tmp_path / "kernels_abc").mkdir()
    (tmp_path / "kernels_abc" / "loop.run_block-75.py311.1.nbc").write_bytes(b"")
    assert not kernels_cold()
    monkeypatch.setattr(fosmc.kernels, "CACHE_DIR", "")  # compiled in memory only: always cold
    assert kernels_cold()


def test_report_sections_name_the_ones_still_running(tmp_path):
    from fosmc.experiments.reproduction.sections import ReportContext, run_sections

    calls = []

    def first(context):
        return "## first", []

    def second(context):
        return "## second", []

    context = ReportContext(folder=tmp_path, scenario=load_scenario("paper"), quick=True, workers=1, analysis={},
                            runs=tmp_path, source="paper")
    run_sections([first, second], context, progress=lambda d, t, s: calls.append((d, t, s)))
    assert [c[:2] for c in calls] == [(0, 2), (1, 2), (2, 2)]
    assert "first, second" in calls[0][2] and calls[1][2].endswith("second") and calls[2][2] == "report sections"
