"""A plug-in controller declares its own gain section: `[my_controller]` in a scenario, validated, per run."""

import os
import subprocess
import sys
import textwrap
import tomllib

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from pydantic import Field

from fosmc import config, registry
from fosmc.config import STRUCTURAL, Positive, ScenarioError, parse_scenario
from fosmc.controllers import CONTROLLERS, ControllerSpec, per_run, register, same_in_batch
from fosmc.problem import batch_key

PLUGIN = textwrap.dedent('''
    """A one-file plug-in controller with its own gain section `[my_controller]`."""
    import numpy as np
    from pydantic import BaseModel, ConfigDict

    from fosmc.config import Positive
    from fosmc.controllers import Controller, ControllerSpec, ControllerState, per_run


    class Gains(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)
        gain: Positive = 1.0
        damping: Positive = 2.0


    class State(ControllerState):
        def __init__(self, batch):
            self.e = np.zeros((batch, 2))


    class MyController(Controller):
        name = "my_controller"

        def __init__(self, h, gain, damping):
            super().__init__(h)
            self.gain = np.asarray(gain, dtype=float).reshape(-1, 1)
            self.damping = np.asarray(damping, dtype=float).reshape(-1, 1)

        def init(self, batch, measurement, reference):
            return State(batch)

        def step(self, t, measurement, reference, state):
            e = reference.chi - measurement.chi
            u = self.gain * e + self.damping * (reference.chi_dot - measurement.chi_dot)
            state.e[...] = e
            return u, state


    def build(problem):
        return MyController(problem.h, per_run(problem.scenarios, "my_controller.gain"),
                            per_run(problem.scenarios, "my_controller.damping"))


    SPEC = ControllerSpec("my_controller", "a PD plug-in with its own gains", build, section="my_controller",
                          gains=Gains)
''')


class Gains(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    gain: Positive = 1.0
    order: int = Field(3, json_schema_extra=STRUCTURAL)


seen: list = []


def _build(problem):
    runs = problem.scenarios
    seen.append((per_run(runs, "my_controller.gain"), runs[0].gains("my_controller")))
    return CONTROLLERS["ntsmc"].build(problem)


@pytest.fixture
def plugin():
    spec = register(ControllerSpec("my_controller", "test plug-in", _build, section="my_controller", gains=Gains))
    seen.clear()
    yield spec
    del CONTROLLERS["my_controller"]
    del registry.GAIN_SECTIONS["my_controller"]


def test_gains_load_from_a_toml_scenario(plugin, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('controllers = ["my_controller"]\n[time]\nfinal = 0.05\n[my_controller]\ngain = 3.5\n',
                    encoding="utf-8")
    s = config.load_scenario(path)
    assert s.gains("my_controller").gain == 3.5
    assert config.get_path(s, "my_controller.gain") == 3.5
    assert s.to_dict()["my_controller"] == {"gain": 3.5, "order": 3}
    assert s.my_controller.gain == 3.5  # a declared section reads like a field
    assert parse_scenario(tomllib.loads(s.to_toml())) == s
    assert s.replace({"my_controller.gain": 2.0}).gains("my_controller").gain == 2.0
    assert parse_scenario({}).gains("my_controller").gain == 1.0  # the model's defaults when the table is absent
    import fosmc

    res = fosmc.simulate(s, "my_controller")
    assert res.message[0] == "reached the final time"
    assert seen and seen[-1][1].gain == 3.5


@pytest.mark.parametrize("value, why", [(-1, "must be > 0, got -1"), ("2", "must be a number"),
                                        (True, "must be a number")])
def test_a_bad_gain_names_the_field(plugin, value, why):
    with pytest.raises(ScenarioError, match=r"`my_controller\.gain` " + why):
        parse_scenario({"my_controller": {"gain": value}})
    with pytest.raises(ScenarioError, match=r"`my_controller\.gain` must be > 0"):
        parse_scenario({}).replace({"my_controller.gain": -1.0})


def test_errors_of_both_the_schema_and_a_section_are_reported_together(plugin):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"time": {"final": -1}, "my_controller": {"gian": 1.0}})
    text = str(info.value)
    assert "`time.final` must be > 0" in text
    assert "`my_controller.gian` is not a known key; did you mean `gain`?" in text


def test_an_undeclared_table_is_still_an_error(plugin):
    with pytest.raises(ScenarioError, match=r"`my_controler` is not a known key; did you mean `my_controller`\?"):
        parse_scenario({"my_controler": {"gain": 1.0}})
    with pytest.raises(ScenarioError, match=r"`other_controller` is not a known key"):
        parse_scenario({"other_controller": {"gain": 1.0}})


def test_without_the_plugin_the_table_is_an_error():
    with pytest.raises(ScenarioError, match=r"`my_controller` is not a known key"):
        parse_scenario({"my_controller": {"gain": 1.0}})


def test_a_section_cannot_shadow_the_schema_or_come_half_declared():
    with pytest.raises(ValueError, match="section of the scenario schema"):
        register(ControllerSpec("x_ctl", "x", _build, section="time", gains=Gains))
    with pytest.raises(ValueError, match="gain section named 'ntsmc' is declared already"):
        register(ControllerSpec("x_ctl", "x", _build, section="ntsmc", gains=Gains))
    with pytest.raises(ValueError, match="both or neither"):
        register(ControllerSpec("x_ctl", "x", _build, section="x_ctl"))
    assert "x_ctl" not in CONTROLLERS


def test_a_batch_with_per_run_gains(plugin):
    import fosmc

    base = parse_scenario({"controllers": ["my_controller"], "time": {"final": 0.05}})
    runs = [base.replace({"my_controller.gain": g}) for g in (1.0, 2.0, 4.0)]
    res = fosmc.simulate(runs, "my_controller")
    assert len(res.message) == 3
    gains, first = seen[-1]
    np.testing.assert_array_equal(gains, [1.0, 2.0, 4.0])
    assert first.gain == 1.0
    with pytest.raises(ValueError, match="`my_controller.gain` must be the same in every run"):
        same_in_batch(runs, "my_controller.gain")


def test_sweep_reuse_uses_the_declared_section(plugin):
    from fosmc.experiments.engine import reuse

    assert reuse.controller_sections("my_controller") == ("my_controller",)
    assert "my_controller" in reuse.ignored_fields("ntsmc")
    assert "my_controller" not in reuse.ignored_fields("my_controller")


def test_sweep_and_montecarlo_of_a_plugin_gain_on_two_local_workers(tmp_path):
    """Entry-point plug-in: `--set`, `--grid my_controller.gain=...` and Monte Carlo with `-c my_controller`."""
    (tmp_path / "my_plugin.py").write_text(PLUGIN, encoding="utf-8")
    dist = tmp_path / "my_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-plugin\nVersion: 0.1\n", encoding="utf-8")
    (dist / "entry_points.txt").write_text("[fosmc.controllers]\nmy_controller = my_plugin:SPEC\n", encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    scenario = tmp_path / "s.toml"
    scenario.write_text('controllers = ["my_controller", "ntsmc"]\n[time]\nfinal = 0.05\n'
                        '[my_controller]\ngain = 3.0\n', encoding="utf-8")

    def fosmc(*args, ok=True):
        proc = subprocess.run([sys.executable, "-m", "fosmc", *args], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=300)
        assert (proc.returncode == 0) == ok, proc.stdout + proc.stderr
        return proc.stdout + proc.stderr

    assert "[my_controller]\ngain = 5" in fosmc("scenarios", "show", "paper", "--set", "my_controller.gain=5")
    assert "`my_controller.gain` must be > 0" in fosmc("scenarios", "show", "paper", "--set", "my_controller.gain=-1",
                                                       ok=False)
    import pandas as pd

    fosmc("sweep", str(scenario), "--grid", "my_controller.gain=1,2,4", "-c", "my_controller", "-c", "ntsmc",
          "--executor", "local", "--workers", "2", "--no-plot", "-o", str(tmp_path / "sw"))
    runs = pd.read_csv(tmp_path / "sw" / "runs.csv")
    ours = runs[runs.controller == "my_controller"]
    assert len(ours) == 3 and ours["success"].all(), ours["message"].tolist()
    assert sorted(ours["grid.my_controller.gain"]) == [1.0, 2.0, 4.0]
    assert ours["l2_y"].nunique() == 3  # each worker built the controller with its run's gain
    fosmc("montecarlo", str(scenario), "-n", "2", "-c", "my_controller", "--executor", "local", "--workers", "2",
          "--no-plot", "-o", str(tmp_path / "mc"))
    runs = pd.read_csv(tmp_path / "mc" / "runs.csv")
    ours = runs[runs.controller == "my_controller"]
    assert len(ours) == 2 and ours["success"].all(), ours["message"].tolist()


def test_a_required_gain_without_its_table_is_named_when_read():
    class Required(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)
        k: Positive

    register(ControllerSpec("req_ctl", "x", _build, section="req_ctl", gains=Required))
    try:
        s = parse_scenario({})
        with pytest.raises(ScenarioError, match=r"`req_ctl\.k` is required"):
            s.gains("req_ctl")
        assert parse_scenario({"req_ctl": {"k": 2}}).gains("req_ctl").k == 2.0
        with pytest.raises(ScenarioError, match="not a declared gain section"):
            s.gains("nope")
    finally:
        del CONTROLLERS["req_ctl"]
        del registry.GAIN_SECTIONS["req_ctl"]


def test_the_shipped_controllers_declare_their_sections_like_a_plugin():
    from fosmc.controllers.gains import NTSMCSettings, ProposedSettings

    assert {name: CONTROLLERS[name].section for name in ("proposed", "proposed_no_nn_matched", "ntsmc")} == {
        "proposed": "controller", "proposed_no_nn_matched": "controller", "ntsmc": "ntsmc"}
    assert config.gain_sections()["controller"] is ProposedSettings
    assert config.gain_sections()["ntsmc"] is NTSMCSettings
    assert "controller" not in config.Scenario.model_fields  # not a fixed part of the schema
    s = parse_scenario({"controller": {"alpha": 0.5}})
    assert s.controller is s.gains("controller") and s.controller.alpha == 0.5


def test_a_plugins_structural_field_keeps_runs_apart(plugin):
    assert "my_controller.order" in config.structural_paths()
    assert "my_controller.gain" not in config.structural_paths()
    base = parse_scenario({})
    assert batch_key(base) == batch_key(base.replace({"my_controller.gain": 2.0}))
    assert batch_key(base) != batch_key(base.replace({"my_controller.order": 5}))
    with pytest.raises(ValueError, match="`my_controller.order` must be the same in every run of a batch"):
        import fosmc

        fosmc.build_controller("my_controller", [base, base.replace({"my_controller.order": 5})])


def test_the_schema_does_not_import_the_controllers():
    """Issue 9.4: config ↔ controllers is no circle; config knows the controllers only through fosmc.registry."""
    code = ("import sys, fosmc.registry\n"
            # a leaf ('fosmc.simulate' is the deprecated alias fosmc registers, no module loaded)
            "assert sorted(m for m in sys.modules if m.startswith('fosmc')) == ['fosmc', 'fosmc._version', "
            "'fosmc.registry', 'fosmc.simulate']\n"
            "assert not getattr(sys.modules['fosmc.simulate'], '__file__', None)\n"
            "import fosmc.config\n"
            "assert not [m for m in sys.modules if m.startswith('fosmc.controllers')], sorted(sys.modules)\n"
            "s = fosmc.config.parse_scenario({'controllers': ['proposed'], 'controller': {'alpha': 0.5}})\n"
            "assert s.controller.alpha == 0.5 and 'fosmc.kernels' not in sys.modules\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
