"""Scenario schema: defaults, TOML round trip, and errors that name the field and the value."""

import math

import pytest

from fosmc.config import (
    Scenario,
    ScenarioError,
    apply_overrides,
    get_path,
    load_scenario,
    parse_scenario,
    shipped_scenarios,
)


def test_defaults_validate():
    s = Scenario()
    assert s.time.step == 1e-3 and s.time.n_steps == 20000
    assert s.controllers == ["ntsmc", "proposed_delta0", "proposed"]


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"controller": {"alpha": 1.2}}, "`controller.alpha` must lie in (0, 1), got 1.2"),
        ({"controller": {"alpha": 0.0}}, "`controller.alpha` must lie in (0, 1), got 0.0"),
        ({"controller": {"P1": [1.0, -2.0]}}, "`controller.P1` must be > 0 in both channels, got [1.0, -2.0]"),
        ({"controller": {"attenuation": 0}}, "`controller.attenuation` must be > 0, got 0"),
        ({"controller": {"alfa": 0.5}}, "`controller.alfa` is not a known key; did you mean `alpha`?"),
        ({"time": {"step": -1e-3}}, "`time.step` must lie in (0, 0.1] s, got -0.001"),
        ({"time": {"integrator": "euler"}}, "`time.integrator` must be 'rk4' or 'rk45', got 'euler'"),
        ({"mismatch": {"mass": -1.5}}, "`mismatch.mass` must be > -1"),
        ({"ntsmc": {"p": 7, "q": 3}}, "`ntsmc.p / ntsmc.q` must lie in (1, 2)"),
        ({"ntsmc": {"p": 4, "q": 3}}, "must be odd"),
        ({"controllers": ["pid"]}, "unknown controller 'pid'"),
        ({"reference": {"kind": "sinusoid"}}, "`reference.y` and `reference.theta` are required"),
        ({"disturbance": {"terms": [{"kind": "noise", "std": [1, 1, 1], "cutoff": -2}]}},
         "`disturbance.terms.0.cutoff` must be > 0, got -2"),
        ({"disturbance": {"terms": [{"kind": "wind"}]}}, "`disturbance.terms.0`"),
        ({"bogus": 1}, "`bogus` is not a known key"),
        ({"time": {"final": 1.0005, "step": 1e-3}}, "whole number"),
    ],
)
def test_bad_values_are_named(data, needle):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert needle in str(info.value)


def test_several_problems_are_all_reported():
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"controller": {"alpha": 2.0, "Q": [0, 1]}})
    text = str(info.value)
    assert "`controller.alpha`" in text and "`controller.Q`" in text


def test_frozen():
    s = Scenario()
    with pytest.raises(Exception):
        s.seed = 3  # type: ignore[misc]


def test_toml_round_trip(tmp_path):
    s = parse_scenario(
        {
            "name": "rt",
            "controller": {"alpha": 0.3, "network": {"nodes": 5}},
            "disturbance": {"terms": [{"kind": "sinusoid", "amplitude": [1, 2, 3], "frequency": [0.5, 0.5, 1]},
                                      {"kind": "noise", "std": [0.1, 0.1, 0.05], "cutoff": 5.0}]},
            "reference": {"kind": "sinusoid", "y": {"amplitude": [1.0], "frequency": [0.1]},
                          "theta": {"offset": 1.5, "amplitude": [0.2], "frequency": [0.2]}},
            "actuator": {"torque_limit": 8.0},
        }
    )
    path = tmp_path / "s.toml"
    path.write_text(s.to_toml())
    assert load_scenario(path) == s


def test_shipped_scenarios_load():
    names = shipped_scenarios()
    assert "paper" in names
    for name in names:
        assert isinstance(load_scenario(name), Scenario)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="neither a file nor a shipped scenario"):
        load_scenario("no-such-scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("[time\nstep = 1")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)


def test_overrides_by_dotted_path():
    s = Scenario()
    t = apply_overrides(s, {"controller.alpha": 0.7, "controller.A.1": 5.0, "mismatch.mass": 0.3})
    assert t.controller.alpha == 0.7 and t.controller.A == (s.controller.A[0], 5.0) and t.mismatch.mass == 0.3
    assert get_path(t, "controller.A.1") == 5.0
    assert s.controller.alpha == 0.25  # the original is untouched
    with pytest.raises(ScenarioError, match="`controller.alfa` is not a field of the scenario; did you mean `controller.alpha`"):
        apply_overrides(s, {"controller.alfa": 0.1})
    with pytest.raises(ScenarioError, match="`controller.alpha` must lie in"):
        apply_overrides(s, {"controller.alpha": 1.5})
    with pytest.raises(ScenarioError, match="not an index"):
        apply_overrides(s, {"controller.A.2": 1.0})


def test_infinite_values_rejected():
    with pytest.raises(ScenarioError, match="`robot.mass` must be > 0, got inf"):
        parse_scenario({"robot": {"mass": math.inf}})


def test_model_level_rules_name_their_table():
    with pytest.raises(ScenarioError, match=r"`reference.y`: `amplitude`, `frequency` and `phase` must have one entry"):
        parse_scenario({"reference": {"kind": "sinusoid", "y": {"amplitude": [1.0], "frequency": []},
                                      "theta": {"offset": 1.5}}})
    with pytest.raises(ScenarioError, match=r"`disturbance.terms.0`: `stop` must be > `start`, got stop = 5.0, start = 10.0"):
        parse_scenario({"disturbance": {"terms": [{"kind": "step", "amplitude": [1, 0, 0], "start": 10.0, "stop": 5.0}]}})
    with pytest.raises(ScenarioError, match=r"`controller.derivative.tol` must lie in \[1e-12, 1\), got 2.0"):
        parse_scenario({"controller": {"derivative": {"tol": 2.0}}})
