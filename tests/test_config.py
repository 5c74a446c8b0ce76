"""Scenario schema: defaults, TOML round trip, and errors that name the field and the value."""

import math

import pytest

from fosmc.config import (
    Scenario,
    ScenarioError,
    apply_overrides,
    gain_sections,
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


# ---------------------------------------------------------------------------- strict types, every numeric field
#: A scenario with every optional table filled, so that every numeric field of the schema has a value.
FULL = {
    "reference": {"kind": "sinusoid", "y": {"offset": 0.1, "amplitude": [1.0], "frequency": [0.1], "phase": [0.0]},
                  "theta": {"offset": 1.5, "amplitude": [0.2], "frequency": [0.2], "phase": [0.1]}},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1, 2, 3], "frequency": [0.5, 0.5, 1], "phase": [0, 0, 0]},
        {"kind": "step", "amplitude": [1, 0, 0], "start": 1.0, "stop": 2.0},
        {"kind": "noise", "std": [0.1, 0.1, 0.05], "cutoff": 5.0, "components": 8},
        {"kind": "decaying", "amplitude": [1, 1, 1], "rate": 2.0, "frequency": [0, 0, 0], "phase": [1, 1, 1]},
    ]},
    "actuator": {"torque_limit": 8.0},
    "controller": {"derivative": {"tol": 1e-6}, "network": {"width": 0.5}},
    "uncertainty": {"mass": {"kind": "normal", "mean": 0.0, "std": 0.1, "range": [-0.2, 0.2]}},
    "plant": {"contact_timeconst": 0.01, "wheel_spin_inertia": 1e-4},
}


def _numeric_leaves(node, path=""):
    """(path, model class, field) of every number in a validated scenario (list entries one by one)."""
    from pydantic import BaseModel

    if isinstance(node, BaseModel):
        names = list(type(node).model_fields) + (list(gain_sections()) if isinstance(node, Scenario) else [])
        for name in names:
            value = getattr(node, name)
            where = f"{path}.{name}" if path else name
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                yield where, type(node).__name__, name
            elif isinstance(value, (list, tuple)) and value and all(isinstance(v, (int, float)) for v in value):
                for k in range(len(value)):
                    yield f"{where}.{k}", type(node).__name__, name
            elif isinstance(value, (list, tuple)):
                for k, item in enumerate(value):
                    yield from _numeric_leaves(item, f"{where}.{k}")
            else:
                yield from _numeric_leaves(value, where)


def _schema_numeric_fields():
    """(model class, field) of every field whose type is a number or holds numbers, from the schema itself."""
    import typing

    from pydantic import BaseModel

    found, seen, todo = set(), set(), [Scenario, *gain_sections().values()]
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.add(model)
        for name, info in model.model_fields.items():
            stack = [info.annotation]
            while stack:
                ann = stack.pop()
                if isinstance(ann, type) and issubclass(ann, BaseModel):
                    todo.append(ann)
                elif ann in (int, float):
                    found.add((model.__name__, name))
                stack.extend(typing.get_args(ann))
    return found


# The waypoint reference's numbers (a reference kind FULL cannot hold at the same time).
FULL_WAYPOINTS = {"time": {"final": 1.0}, "reference": {"kind": "waypoints", "waypoints": {
    "times": [0.0, 0.5, 1.0], "y": [0.0, 0.1, 0.0], "theta": [1.5, 1.4, 1.6]}}}
#: Plane paths (reference.kind = "path"), every kind, every limit and pose field given.
_LIMITS = {"max_speed": 2.0, "max_yaw_rate": 3.0, "max_acceleration": 4.0, "max_yaw_acceleration": 5.0,
           "max_wheel_speed": 40.0, "torque_margin": 0.1, "min_speed": 0.01}
FULL_PATHS = [
    {"time": {"final": 1.0}, "controllers": ["kanayama_pd", "backstepping", "pose_fosmc"],
     "initial": {"offset": [0.1, -0.1, 0.2], "velocity": [0.1, 0.0]},
     "sensor": {"noise_pose": [0.001, 0.001, 0.001], "noise_nu": [0.01, 0.01]},
     "pose_fosmc": {"network": {"width": 0.8}},
     "reference": {"kind": "path", "limits": _LIMITS,
                   "path": {"kind": kind, "origin": [1.0, 2.0], "rotation": 0.5, **params}}}
    for kind, params in (("circle", {"radius": 1.5, "speed": 0.4}),
                         ("figure8", {"half_width": 2.0, "half_height": 1.0, "period": 20.0}),
                         ("lemniscate", {"half_width": 2.0, "period": 20.0}),
                         ("line", {"speed": 0.3}),
                         ("sinusoid", {"speed": 0.3, "amplitude": 0.2, "wavelength": 3.0, "phase": 0.1}),
                         ("spline", {"times": [0.0, 0.5, 1.0], "x": [0.0, 0.2, 0.4], "y": [0.0, 0.1, 0.0]}))
]


def test_every_numeric_field_is_strict():
    """A bool or a string where a number belongs is an error naming the field; ints for floats stay accepted."""
    fulls = [parse_scenario(FULL), parse_scenario(FULL_WAYPOINTS)] + [parse_scenario(p) for p in FULL_PATHS]
    leaves = [(full, leaf) for full in fulls for leaf in _numeric_leaves(full)]
    covered = {(cls, name) for _, (_, cls, name) in leaves}
    assert _schema_numeric_fields() <= covered, _schema_numeric_fields() - covered  # no numeric field left out
    for full, (path, _, _) in leaves:
        for bad in (True, "0.5"):
            with pytest.raises(ScenarioError) as info:
                apply_overrides(full, {path: bad})
            assert f"`{path}` must be a" in str(info.value) and repr(bad) in str(info.value), (path, str(info.value))


def test_strict_numbers_from_toml_and_ints_for_floats(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[robot]\nwheel_radius = true\n")
    with pytest.raises(ScenarioError, match=r"`robot.wheel_radius` must be a number \(true/false is not a number\)"):
        load_scenario(path)
    path.write_text('[robot]\nwheel_radius = "0.5"\n')
    with pytest.raises(ScenarioError, match=r"`robot.wheel_radius` must be a number \(text is not a number"):
        load_scenario(path)
    path.write_text("[robot]\nmass = 12\n[controller]\nP1 = [100, 200]\n")
    s = load_scenario(path)
    assert s.robot.mass == 12.0 and isinstance(s.robot.mass, float) and s.controller.P1 == (100.0, 200.0)
    with pytest.raises(ScenarioError, match=r"`controller.network.nodes` must be an integer"):
        parse_scenario({"controller": {"network": {"nodes": True}}})
    with pytest.raises(ScenarioError, match=r"`seed` must be an integer"):
        parse_scenario({"seed": "3"})


# ---------------------------------------------------------------------------- inputs that used to raise
@pytest.mark.parametrize("time, needle", [
    ({"final": 1e308}, "`time.final` / `time.step` must be at most 1e+09 control periods, got 1e+308 / 0.001 = inf"),
    ({"step": 5e-324}, "`time.final` / `time.step` must be at most 1e+09 control periods, got 20.0 / 5e-324 = inf"),
    ({"final": 2e6}, "got 2000000.0 / 0.001 = 2e+09"),
])
def test_huge_step_counts_are_refused_not_overflowing(time, needle):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"time": time})
    assert needle in str(info.value)


def test_reference_frequency_above_nyquist_is_refused():
    data = {"reference": {"kind": "sinusoid", "y": {"amplitude": [1.0], "frequency": [1e308]}, "theta": {"offset": 1.5}}}
    with pytest.raises(ScenarioError, match=r"`reference.y.frequency.0` must be at most the Nyquist frequency "
                                            r"1/\(2 time.step\) = 500 Hz of the control grid, got 1e\+308"):
        parse_scenario(data)
    data["reference"]["y"]["frequency"] = [500.0]  # at Nyquist: accepted
    assert parse_scenario(data).reference.y.frequency == [500.0]


def test_unreadable_files_are_clean_errors(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "café"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"is not UTF-8 text \(TOML must be\): byte 0xe9 at position 11"):
        load_scenario(path)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")
    with pytest.raises(ScenarioError, match="nests arrays or tables too deeply"):
        load_scenario(deep)
    medium = tmp_path / "medium.toml"  # deep enough for the schema's limit, shallow enough for tomllib
    medium.write_text("[controller]\nA = " + "[" * 100 + "]" * 100 + "\n")
    with pytest.raises(ScenarioError, match="nest more than 32 levels deep"):
        load_scenario(medium)
    with pytest.raises(ScenarioError, match="is not a file"):
        load_scenario(tmp_path)
    # an override is checked on its own (the rest is a valid scenario's): 2 levels of path + 31 of value
    nested: list = []
    for _ in range(29):  # 30 levels
        nested = [nested]
    with pytest.raises(ScenarioError, match=r"\(with overrides\): tables and arrays nest more than 32 levels deep"):
        apply_overrides(load_scenario("paper"), {"controller.A": [nested]})
    with pytest.raises(ScenarioError, match="controller.A"):  # 32 levels in all: the depth check passes, the schema refuses
        apply_overrides(load_scenario("paper"), {"controller.A": nested})


def test_huge_bad_values_are_shown_short():
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"controller": {"alpha": [1.0] * 10000}})
    assert len(str(info.value)) < 300 and str(info.value).endswith("...")


def test_engine_substeps_are_bounded():
    """A MuJoCo step of 2.5e-12 s (found by fuzzing) would take 4·10⁸ engine steps per control period."""
    with pytest.raises(ScenarioError, match=r"`plant.timestep` must give at most 10000 MuJoCo steps per control period "
                                            r"`time.step`, got 0.001 / 2.5e-12 = 4e\+08"):
        parse_scenario({"plant": {"kind": "mujoco", "timestep": 2.5e-12}})
    assert parse_scenario({"plant": {"timestep": 2.5e-12}}).plant.kind == "model"  # only the engine's steps matter


# ---------------------------------------------------------------------------- batch structure
def test_one_declaration_says_what_a_batch_must_share():
    """Issue 9.4: the structural marks on the schema and the gain sections are the only list of batch keys."""
    from fosmc.config import structural_paths
    from fosmc.problem import STRUCTURAL_PATHS, batch_key

    paths = structural_paths()
    assert STRUCTURAL_PATHS == paths
    assert set(paths) == {
        "time", "reference", "stop.min_abs_sin", "controllers", "friction.smoothing", "plant.kind",
        "controller.alpha", "controller.derivative", "controller.network.nodes", "controller.network.layout",
        "controller.network.width", "controller.network.error_range", "controller.network.error_rate_range",
        "controller.switching.kind", "ntsmc.p", "ntsmc.q", "ntsmc.switching.kind",
        # the rivals of the tournament (issue 19)
        "lqr.schedule_step", "nmpc.rate", "nmpc.horizon", "nmpc.max_iter", "adaptive_nn_smc.network.nodes",
        "adaptive_nn_smc.network.layout", "adaptive_nn_smc.network.width", "adaptive_nn_smc.network.error_range",
        "adaptive_nn_smc.network.error_rate_range",
        # the full-pose controllers (issue 18)
        "pose_fosmc.alpha", "pose_fosmc.derivative", "pose_fosmc.network.nodes", "pose_fosmc.network.layout",
        "pose_fosmc.network.width", "pose_fosmc.network.zeta_range", "pose_fosmc.network.error_range",
        "pose_fosmc.switching.kind"}
    s = load_scenario("paper")
    for path in paths:  # each is a real path, and changing it changes the batch key
        assert get_path(s, path) is not None or path.endswith("network.width")  # width None: from the spacing
    assert batch_key(s) != batch_key(s.replace({"controller.alpha": 0.5}))
    assert batch_key(s) != batch_key(s.replace({"ntsmc.p": 5, "ntsmc.q": 3}))
    assert batch_key(s) == batch_key(s.replace({"controller.A.0": 1.0, "ntsmc.gain.1": 3.0, "robot.mass": 12.0}))


def test_the_shipped_gain_sections_keep_their_place_in_toml():
    """[controller] and [ntsmc] are declared sections, yet read, write and override as before."""
    s = load_scenario("paper")
    import tomllib

    data = tomllib.loads(s.to_toml())
    assert data["controller"]["alpha"] == s.controller.alpha and data["ntsmc"]["p"] == s.ntsmc.p
    assert parse_scenario(data) == s
    assert s != s.replace({"controller.A.0": 1.0})  # the sections take part in equality
    with pytest.raises(AttributeError, match="nope"):
        s.nope


# ---------------------------------------------------------------------------- plausible ranges (issue 16 §4)
#: Numeric fields without a plausible range, each with the reason it needs none.
NO_PLAUSIBLE_RANGE = {
    "seed": "bounded [0, 2⁶³ − 1] by its rule",
    "time.step": "bounded (0, 0.1] s", "time.final": "time.final / time.step ≤ 1e9",
    "time.substeps": "bounded [1, 1000]", "time.rtol": "bounded (0, 1)", "time.atol": "a tolerance, > 0",
    "reference.min_abs_sin": "bounded (0, 1)", "stop.min_abs_sin": "bounded (0, 1)",
    "reference.y.frequency": "at most the Nyquist frequency of the control grid",
    "reference.theta.frequency": "at most the Nyquist frequency of the control grid",
    "reference.y.phase": "an angle: any finite value is one", "reference.theta.phase": "an angle",
    "reference.path.rotation": "an angle", "reference.path.phase": "an angle",
    "reference.path.times": "cover the horizon (or a period of a closed spline)",
    "reference.limits.torque_margin": "bounded [0, 1)",
    "pose_fosmc.alpha": "bounded (0, 1)", "pose_fosmc.derivative.tol": "bounded [1e-12, 1)",
    "pose_fosmc.network.nodes": "bounded [1, 4096]",
    "disturbance.terms.phase": "an angle", "reference.waypoints.times": "cover the horizon, spaced for the chart grid",
    "disturbance.terms.start": "a time: past time.final it never acts", "disturbance.terms.stop": "a time, as start",
    "disturbance.terms.components": "bounded [1, 1024]",
    "controller.alpha": "bounded (0, 1)", "controller.derivative.tol": "bounded [1e-12, 1)",
    "controller.network.nodes": "bounded [1, 4096]", "ntsmc.p": "odd, 1 < p/q < 2", "ntsmc.q": "odd, 1 < p/q < 2",
    "adaptive_nn_smc.network.nodes": "bounded [1, 4096]", "lqr.schedule_step": "bounded [0.001, 10] s",
    "nmpc.rate": "bounded [0.5, 1000] Hz", "nmpc.horizon": "bounded [1, 200]", "nmpc.max_iter": "bounded [1, 3000]",
    **{f"plant.{k}": "bounded by its rule (MuJoCo's own limits)" for k in (
        "wheel_friction", "timestep", "iterations", "tolerance", "noslip_iterations", "contact_timeconst",
        "contact_dampratio", "caster_share")},
}


def _leaf_types(annotation):
    import typing

    if typing.get_origin(annotation) is typing.Annotated:
        return _leaf_types(typing.get_args(annotation)[0])
    if typing.get_origin(annotation) is typing.Literal:
        return []
    args = typing.get_args(annotation)
    return [annotation] if not args else [t for a in args for t in _leaf_types(a)]


def _tables(annotation):
    """The table models a field's annotation holds (a table, an optional one, a list of kinds of table)."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _tables(arg)]


def _fields_without_range(model, prefix):
    for name, info in model.model_fields.items():
        path = prefix + name
        if path.startswith("uncertainty."):
            continue  # each draw is validated as the field it sets, plausible range included
        tables = _tables(info.annotation)
        if tables:
            for table in tables:
                yield from _fields_without_range(table, path + ".")
        elif any(t in (int, float) for t in _leaf_types(info.annotation)) \
                and "plausible" not in (info.json_schema_extra or {}):
            yield path


def test_every_physical_field_has_a_plausible_range_with_its_reason():
    missing = set(_fields_without_range(Scenario, ""))
    for section, model in gain_sections().items():
        missing |= set(_fields_without_range(model, section + "."))
    assert missing == set(NO_PLAUSIBLE_RANGE), missing ^ set(NO_PLAUSIBLE_RANGE)
    from fosmc.config import plausible_fields

    for path, info in plausible_fields().items():  # the range and its reason are in the description the page shows
        lo_hi = info.json_schema_extra["plausible"]
        assert "plausible [" in info.description and info.json_schema_extra["plausible_why"] in info.description, path
        assert all(lo <= hi for lo, hi in (lo_hi if isinstance(lo_hi[0], (list, tuple)) else [lo_hi])), path
    assert Scenario().allow_implausible == []  # every default lies inside its range
    for name in shipped_scenarios():
        assert load_scenario(name).allow_implausible == []  # and every shipped scenario


@pytest.mark.parametrize("path, value", [
    ("controller.network.width", 1e308), ("controller.A.0", 5e-324), ("robot.wheel_radius", 1e6),
    ("robot.inertia", 1e300), ("initial.x", 1e308), ("robot.mass", 1e-9), ("mismatch.mass", 50.0),
    ("disturbance.terms", [{"kind": "decaying", "amplitude": [1e9, 0.0, 0.0], "rate": 1.0}]),
])
def test_physical_nonsense_is_refused_naming_the_field_and_the_way_out(path, value):
    base = load_scenario("paper")
    with pytest.raises(ScenarioError) as info:
        apply_overrides(base, {path: value})
    text = str(info.value)
    shown = path if path != "disturbance.terms" else "disturbance.terms.0.amplitude.0"
    assert f"`{shown}` = " in text and "plausible range" in text and "allow_implausible" in text, text
    field = shown.rsplit(".", 1)[0] if shown[-1].isdigit() else shown
    field = ".".join(p for p in field.split(".") if not p.isdigit())
    opted = apply_overrides(base, {path: value, "allow_implausible": [field]})  # the explicit opt-out
    assert opted.allow_implausible == [field]
    assert parse_scenario(__import__("tomllib").loads(opted.to_toml())) == opted  # it survives a round trip
    with pytest.raises(ScenarioError, match="plausible range"):  # an opt-out for one field is for that field only
        apply_overrides(opted, {"robot.mass": 1e9} if path != "robot.mass" else {"robot.inertia": 1e9})


def test_allow_implausible_names_real_fields_only():
    with pytest.raises(ScenarioError, match=r"`allow_implausible` names 'robot.wheel_radus'.*did you mean 'robot.wheel_radius'"):
        parse_scenario({"allow_implausible": ["robot.wheel_radus"]})
    with pytest.raises(ScenarioError, match="not a field with a plausible range"):
        parse_scenario({"allow_implausible": ["time.step"]})
    with pytest.raises(ScenarioError, match="`robot.wheel_radius` must be > 0"):  # the hard rule holds regardless
        parse_scenario({"allow_implausible": ["robot.wheel_radius"], "robot": {"wheel_radius": -1.0}})


# ---------------------------------------------------------------------------- text and seeds (issue 16 §4)
def test_user_text_is_bounded():
    from fosmc.config import MAX_NAME, MAX_TEXT

    parse_scenario({"name": "n" * MAX_NAME, "description": "d" * MAX_TEXT})
    for data, field in (({"name": "n" * (MAX_NAME + 1)}, "name"), ({"name": "x" * 1_000_000}, "name"),
                        ({"name": ""}, "name"), ({"name": "two\nlines"}, "name"),
                        ({"description": "d" * (MAX_TEXT + 1)}, "description")):
        with pytest.raises(ScenarioError, match=f"`{field}` must be"):
            parse_scenario(data)


def test_seed_is_bounded_to_what_every_writer_stores():
    parse_scenario({"seed": 2**63 - 1})
    for seed in (2**63, 99999999999999999999):
        with pytest.raises(ScenarioError, match="`seed` must be less than or equal to 9223372036854775807"):
            parse_scenario({"seed": seed})


def test_waypoints_too_close_for_the_chart_check_are_refused_with_the_memory_it_would_need():
    for gap, memory in ((1e-6, "GiB"), (1e-12, "GiB")):
        data = {"time": {"final": 1.0}, "reference": {"kind": "waypoints", "waypoints": {
            "times": [0.0, gap, 1.0], "y": [0.0, 0.0, 0.1], "theta": [1.0, 1.0, 1.1]}}}
        with pytest.raises(ScenarioError, match=rf"`reference.waypoints.times`: times.0 = 0.0 and times.1 = {gap!r} "
                                                rf"are only .* grid points \(about [0-9.e+]+ {memory} of memory\)"):
            parse_scenario(data)
    ok = {"time": {"final": 1.0}, "reference": {"kind": "waypoints", "waypoints": {
        "times": [0.0, 1e-5, 1.0], "y": [0.0, 0.0, 0.1], "theta": [1.0, 1.0, 1.1]}}}
    parse_scenario(ok)  # 1e-5 s apart over 1 s: 4e6 points, within the cap


def test_a_scenario_file_named_after_a_shipped_one_takes_its_file_name(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('name = "paper"\n')
    assert load_scenario(path).name == "mine"
    path.write_text('name = "not-shipped"\n')
    assert load_scenario(path).name == "not-shipped"
