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
