"""`fosmc scenarios show`, `--set PATH=VALUE` on every command that takes a scenario, and tune's TOML."""

import json
import tomllib

import pytest
from typer.testing import CliRunner

from fosmc.cli import app
from fosmc.config import ScenarioError, get_path, load_scenario, parse_scenario, shipped_scenarios
from fosmc.overrides import apply_sets, parse_set, shipped_text, toml_value, tuned_toml

runner = CliRunner()

SHORT = """
name = "set-test"
controllers = ["ntsmc", "proposed"]
[time]
final = 0.2
[initial]
error = [0.1, 0.1]
[actuator]
torque_limit = 10.0
"""


# ---------------------------------------------------------------------------- scenarios show
@pytest.mark.parametrize("name", shipped_scenarios())
def test_scenarios_show_prints_the_shipped_file_with_comments(name):
    res = runner.invoke(app, ["scenarios", "show", name])
    assert res.exit_code == 0, res.output
    shown, shipped = res.stdout.splitlines(), shipped_text(name).splitlines()
    changed = [(a, b) for a, b in zip(shown, shipped) if a != b]
    assert len(shown) == len(shipped) and len(changed) == 1  # the file as shipped, but for one note:
    assert changed[0][0].startswith(f'name = "{name}"  # rename me') and changed[0][1] == f'name = "{name}"'
    assert "#" in res.stdout  # the comments are there: every shipped scenario explains its choices
    assert parse_scenario(tomllib.loads(res.stdout)) == load_scenario(name)


def test_a_copy_of_a_shipped_scenario_is_not_titled_as_the_shipped_one(tmp_path):
    """`scenarios show paper > mine.toml`, then run it: results are titled "mine", not "paper"."""
    res = runner.invoke(app, ["scenarios", "show", "paper"])
    (tmp_path / "mine.toml").write_text(res.stdout)
    mine = load_scenario(tmp_path / "mine.toml")
    assert mine.name == "mine" and mine.replace({"name": "paper"}) == load_scenario("paper")
    (tmp_path / "paper.toml").write_text(res.stdout)  # saved under the shipped name: the name it says
    assert load_scenario(tmp_path / "paper.toml").name == "paper"
    (tmp_path / "renamed.toml").write_text(res.stdout.replace('name = "paper"', 'name = "my study"', 1))
    assert load_scenario(tmp_path / "renamed.toml").name == "my study"
    out = tmp_path / "o"
    res = runner.invoke(app, ["simulate", str(tmp_path / "mine.toml"), "-c", "ntsmc", "--no-plot", "--out", str(out),
                              "--set", "time.final=0.05"])
    assert res.exit_code == 0 and "mine: L²" in res.stdout, res.output
    meta = json.loads((out / "ntsmc.json").read_text())
    assert meta["metadata"]["overrides"] == {"time.final": 0.05}  # the result lists the --set it ran with
    assert json.loads((out / "metrics.json").read_text())["ntsmc"]["overrides"] == {"time.final": 0.05}


def test_a_table_given_whole_is_merged_and_overlapping_paths_are_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[controller.network]\nlearning_rate = 2.5\nleakage = 0.1\n')
    scn = load_scenario(path)
    merged = apply_sets(scn, ["controller.network={nodes = 5}"])
    assert merged.controller.network.nodes == 5
    assert merged.controller.network.learning_rate == 2.5 and merged.controller.network.leakage == 0.1  # kept
    merged = apply_sets(scn, ["controller={alpha = 0.5, network = {nodes = 3}}"])
    assert (merged.controller.alpha, merged.controller.network.nodes, merged.controller.network.learning_rate) \
        == (0.5, 3, 2.5)
    with pytest.raises(ScenarioError, match=r"`controller.network.nodez` is not a field.*did you mean"):
        apply_sets(scn, ["controller.network={nodez = 5}"])
    for specs in (["controller.A=[1, 2]", "controller.A.0=3"], ["controller.A.0=3", "controller.A=[1, 2]"],
                  ["controller.network={nodes = 5}", "controller.network.nodes=6"]):
        with pytest.raises(ScenarioError, match=r"lies inside `--set controller\.(A|network)`, also given"):
            apply_sets(scn, specs)
    with pytest.raises(ScenarioError, match="given more than once"):
        apply_sets(scn, ["controller.alpha=0.3", "controller.alpha=0.4"])
    res = runner.invoke(app, ["scenarios", "show", "paper", "--set", "controller.A=[1, 2]", "--set",
                              "controller.A.0=3"])
    assert res.exit_code == 2 and "lies inside" in res.output


def test_scenarios_show_resolved_fills_defaults_and_applies_sets():
    res = runner.invoke(app, ["scenarios", "show", "nominal", "--set", "controller.alpha=0.6"])
    assert res.exit_code == 0, res.output
    scn = parse_scenario(tomllib.loads(res.stdout))
    assert scn.controller.alpha == 0.6
    assert "[controller.network]" in res.stdout  # every table, defaults included


def test_scenarios_show_unknown_name_lists_the_shipped_ones():
    res = runner.invoke(app, ["scenarios", "show", "papr"])
    assert res.exit_code == 2
    assert "papr" in res.output and "paper" in res.output


def test_scenarios_without_subcommand_still_lists():
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0
    assert all(name in res.stdout for name in shipped_scenarios())


# ---------------------------------------------------------------------------- parse_set / apply_sets
@pytest.mark.parametrize(
    ("spec", "path", "value"),
    [
        ("controller.alpha=0.5", "controller.alpha", 0.5),
        ("controller.A=[40, 30.5]", "controller.A", [40, 30.5]),
        ("controller.A.0 = 12", "controller.A.0", 12),
        ("time.integrator=rk45", "time.integrator", "rk45"),
        ('time.integrator="rk45"', "time.integrator", "rk45"),
        ("actuator.torque_limit=1e2", "actuator.torque_limit", 100.0),
        ('name="two words"', "name", "two words"),
        ("reference={kind = 'constant', y = {offset = 0.5}, theta = {offset = 1.2}}", "reference",
         {"kind": "constant", "y": {"offset": 0.5}, "theta": {"offset": 1.2}}),
    ],
)
def test_parse_set_reads_toml_values(spec, path, value):
    assert parse_set(spec) == (path, value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("controller.alpha", "PATH=VALUE"),
        ("=3", "dotted path"),
        ("controller.alpha=", "no value"),
        ("controller.A=[1,", "`--set controller.A`"),
        ("name=two words", "`--set name`"),
    ],
)
def test_parse_set_rejects_malformed_specs(spec, needle):
    with pytest.raises(ScenarioError, match=needle.replace("[", r"\[").replace(".", r"\.")):
        parse_set(spec)


def test_apply_sets_validates_like_a_file_and_names_the_path():
    base = load_scenario("nominal")
    changed = apply_sets(base, ["controller.alpha=0.5", "controller.A.1=7", "reference.min_abs_sin=0.3"])
    assert changed.controller.alpha == 0.5 and changed.controller.A == (base.controller.A[0], 7.0)
    assert changed.reference.min_abs_sin == 0.3
    with pytest.raises(ScenarioError, match=r"`controller\.alpha` must lie in \(0, 1\), got 1\.5"):
        apply_sets(base, ["controller.alpha=1.5"])
    with pytest.raises(ScenarioError, match=r"`controler\.alpha` is not a field.*did you mean `controller`"):
        apply_sets(base, ["controler.alpha=0.5"])
    with pytest.raises(ScenarioError, match=r"`time\.integrator`"):
        apply_sets(base, ["time.integrator=euler"])
    with pytest.raises(ScenarioError, match="more than once"):
        apply_sets(base, ["controller.alpha=0.5", "controller.alpha=0.6"])
    assert apply_sets(base, []) is base


# ---------------------------------------------------------------------------- --set on the commands
def test_simulate_set_changes_the_run(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(path), "-c", "ntsmc", "--no-plot", "-o", str(out),
                              "--set", "time.final=0.1", "--set", "ntsmc.gain=[2.0, 3.0]"])
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "ntsmc.json").read_text())
    text = json.dumps(meta)
    assert '"final": 0.1' in text and "[2.0, 3.0]" in text


def test_simulate_set_error_exits_2_naming_the_path(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SHORT)
    res = runner.invoke(app, ["simulate", str(path), "--no-plot", "-o", str(tmp_path / "o"),
                              "--set", "ntsmc.p=4"])
    assert res.exit_code == 2
    assert "ntsmc.p" in res.output and "odd" in res.output
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["montecarlo", "sweep", "tune"])
def test_set_is_validated_by_study_and_tune_commands(tmp_path, command):
    path = tmp_path / "s.toml"
    path.write_text(SHORT)
    extra = {"montecarlo": ["-n", "2"], "sweep": ["-g", "controller.alpha=0.3,0.6"], "tune": []}[command]
    res = runner.invoke(app, [command, str(path), *extra, "--set", "mismatch.mass=-2"])
    assert res.exit_code == 2, res.output
    assert "mismatch.mass" in res.output and "-2" in res.output


def test_sweep_runs_with_set(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SHORT)
    out = tmp_path / "sw"
    res = runner.invoke(app, ["sweep", str(path), "-g", "ntsmc.gain.0=1,2", "-c", "ntsmc", "--executor", "serial",
                              "--no-plot", "-o", str(out), "--set", "time.final=0.1"])
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "study.json").read_text())
    assert manifest["spec"]["scenario"]["time"]["final"] == 0.1


def test_reproduce_passes_set_to_the_reproduction(monkeypatch, tmp_path):
    import fosmc.experiments.reproduction.reproduce as reproduce_module

    seen = {}

    class Stop(Exception):
        pass

    def fake(out, **kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(reproduce_module, "reproduce", fake)
    res = runner.invoke(app, ["reproduce", "-o", str(tmp_path / "r"), "--set", "controller.alpha=0.5",
                              "--set", "time.integrator=rk4"])
    assert isinstance(res.exception, Stop)
    assert seen["settings"] == {"controller.alpha": 0.5, "time.integrator": "rk4"}
    res = runner.invoke(app, ["reproduce", "-o", str(tmp_path / "r"), "--set", "controller.alpha"])
    assert res.exit_code == 2 and "PATH=VALUE" in res.output


def test_reproduce_settings_reach_the_base_scenario(monkeypatch, tmp_path):
    """The real reproduce() applies `settings` before planning (stopped at the plan)."""
    import fosmc.experiments.reproduction.reproduce as reproduce_module

    class Stop(Exception):
        pass

    captured = {}

    def on_plan(specs, base):
        captured["base"] = base
        raise Stop

    with pytest.raises(Stop):
        reproduce_module.reproduce(tmp_path / "r", scenario="nominal", quick=True, workers=1, on_plan=on_plan,
                                   settings={"controller.alpha": 0.6})
    assert captured["base"].controller.alpha == 0.6
    with pytest.raises(ScenarioError, match="controller.alpha"):
        reproduce_module.reproduce(tmp_path / "r", scenario="nominal", quick=True, workers=1,
                                   settings={"controller.alpha": 2.0})


# ---------------------------------------------------------------------------- tune prints TOML
def test_tuned_toml_writes_whole_pairs_in_tables():
    base = load_scenario("nominal")
    best = {"controller.alpha": 0.5, "controller.A.0": 46.54321, "controller.network.learning_rate": 2.0,
            "ntsmc.p": 5, "ntsmc.q": 3, "ntsmc.gain.1": 1234.5}
    text = tuned_toml(base, best)
    data = tomllib.loads(text)
    assert data["controller"]["A"] == [46.5, base.controller.A[1]]
    assert data["controller"]["network"] == {"learning_rate": 2.0}
    assert data["ntsmc"] == {"p": 5, "q": 3, "gain": [base.ntsmc.gain[0], 1230.0]}
    scn = parse_scenario(data)  # accepted as is
    assert scn.controller.A[0] == 46.5 and scn.ntsmc.p == 5
    full = tomllib.loads(tuned_toml(base, best, digits=None))
    assert full["controller"]["A"][0] == 46.54321


def test_toml_value_keeps_floats_floats():
    assert toml_value(112.0) == "112.0" and toml_value(3) == "3" and toml_value([1e-5, True]) == "[1e-05, true]"
    assert tomllib.loads("v = " + toml_value('a "q" \\ b'))["v"] == 'a "q" \\ b'
    with pytest.raises(ValueError):
        toml_value(float("nan"))


def test_tune_output_is_a_scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SHORT)
    res = runner.invoke(app, ["tune", str(path), "-c", "ntsmc", "--budget", "2", "--rounds", "1",
                              "--set", "time.final=0.1"])
    assert res.exit_code == 0, res.output
    data = tomllib.loads(res.stdout)  # the whole stdout, comment line included, is TOML
    assert set(data) == {"ntsmc"} and {"beta", "gain", "p", "q"} <= set(data["ntsmc"])
    scn = parse_scenario(data)
    assert (scn.ntsmc.p, scn.ntsmc.q) in ((7, 5), (5, 3), (9, 5))
    # pasted into the scenario file it is accepted as is
    merged = tmp_path / "tuned.toml"
    merged.write_text(SHORT + "\n" + res.stdout)
    tuned = load_scenario(merged)
    assert get_path(tuned, "ntsmc.gain") == list(data["ntsmc"]["gain"])


def test_a_plane_path_of_another_kind_replaces_the_table():
    """`--set reference.path={kind = ...}`: another kind of path is its own table (defaults for what it omits);
    the same kind merges as any table does."""
    scn = load_scenario("circle")
    other = apply_sets(scn, ['reference.path={kind = "lemniscate", period = 25.0}'])
    assert other.reference.path.kind == "lemniscate" and other.reference.path.period == 25.0
    assert other.reference.path.half_width == 1.5  # the lemniscate's default
    same = apply_sets(scn, ["reference.path={radius = 2.0}"])
    assert same.reference.path.radius == 2.0 and same.reference.path.speed == scn.reference.path.speed
    with pytest.raises(ScenarioError, match=r"`reference.path.radius` is not a known key"):
        apply_sets(scn, ["reference.path.kind=lemniscate"])  # one key of another kind: the circle's stay
