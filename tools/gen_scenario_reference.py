"""Write docs/reference/scenario.md, the scenario reference, from the pydantic schema in fosmc.config.

Every key of a scenario TOML with its type, unit, default and bounds, one table per
``[section]``, read from the models themselves (field annotations, ``Field`` bounds, the
value rules' messages, the descriptions and the model docstrings, the structural marks).
The controllers' gain sections (``[controller]``, ``[ntsmc]``) come from the registry, as
each controller declares them. Run it after changing the schema::

    python tools/gen_scenario_reference.py          # rewrite the page
    python tools/gen_scenario_reference.py --check  # exit 1 if the page is stale

``tests/test_docs.py`` fails while the committed page differs from what this prints.
"""

from __future__ import annotations

import argparse
import inspect
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union

from pydantic import BaseModel
from pydantic.fields import FieldInfo

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "reference" / "scenario.md"

# Units as the descriptions write them; the longest match wins.
_UNITS = ("kg·m²", "N·m·s/rad", "N·s/m", "N·m", "m/s", "rad/s", "1/s", "Hz", "kg", "rad", "N", "m", "s")
_UNIT_LISTS = re.compile(r"^\[([^\]]+)\]")
#: Units of fields whose description does not state one (dimensionless ones say "—").
UNITS = {
    "time.step": "s", "time.final": "s", "mismatch.mass": "1 (relative)", "mismatch.inertia": "1 (relative)",
    "mismatch.wheel_radius": "1 (relative)", "reference.min_abs_sin": "1", "stop.min_abs_sin": "1",
    "controller.alpha": "1", "controller.attenuation": "1", "friction.smoothing": "m/s, rad/s",
    "actuator.torque_limit": "N·m", "reference.y.offset": "m", "reference.y.amplitude": "m",
    "reference.theta.offset": "rad", "reference.theta.amplitude": "rad", "reference.waypoints.times": "s",
    "reference.waypoints.y": "m", "reference.waypoints.theta": "rad", "controller.switching.boundary": "units of r",
    "ntsmc.switching.boundary": "units of s", "disturbance.terms.step.amplitude": "[N, N, N·m]",
    "disturbance.terms.step.start": "s", "disturbance.terms.step.stop": "s",
    "disturbance.terms.decaying.amplitude": "[N, N, N·m]", "disturbance.terms.sinusoid.phase": "rad",
    "controller.network.width": "1 (normalised input)", "disturbance.terms.decaying.frequency": "Hz",
    "controller.network.error_range": "[m, rad]", "controller.network.error_rate_range": "[m/s, rad/s]",
}


def _rule_texts(metadata) -> list[str]:
    """Bounds from Field(ge=..., le=...) and the messages of fosmc.config's value rules."""
    out = []
    for item in metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            if hasattr(item, attr) and type(item).__name__.lower() in (attr, "interval"):
                out.append(f"{sign} {getattr(item, attr)}")
        func = getattr(item, "func", None)
        for cell in getattr(func, "__closure__", None) or ():
            try:
                value = cell.cell_contents
            except ValueError:
                continue
            if isinstance(value, str) and value.startswith("must"):
                out.append(value)
    return out


def _strip(annotation):
    """(bare annotation, extra metadata) through Annotated layers."""
    extra = []
    while typing.get_origin(annotation) is typing.Annotated:
        extra.extend(annotation.__metadata__)
        annotation = annotation.__origin__
    return annotation, extra


def _type_name(annotation) -> str:
    annotation, _ = _strip(annotation)
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is type(None):
        return "none"
    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return "table"
    if origin is Literal:
        return " \\| ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`" for a in args)
    if origin in (Union, types.UnionType):
        names = [_type_name(a) for a in args]
        if all(n.startswith("table") for n in names if n != "none") and len([n for n in names if n != "none"]) > 1:
            names = ["table (one of the kinds below)"] + (["none"] if "none" in names else [])
        return " or ".join(dict.fromkeys(names))
    if origin is tuple:
        return "[" + ", ".join(_type_name(a) for a in args) + "]"
    if origin is list:
        return f"list of {_type_name(args[0])}"
    return getattr(annotation, "__name__", str(annotation))


def _item_rules(annotation) -> list[str]:
    annotation, extra = _strip(annotation)
    rules = _rule_texts(extra)
    for arg in typing.get_args(annotation):
        if typing.get_origin(annotation) in (list, Union, types.UnionType):
            rules += _item_rules(arg)
    return rules


def _unit(path: str, description: str) -> tuple[str, str]:
    """(unit, description without the unit) from the description, or the explicit table."""
    text = description.strip()
    if path in UNITS:
        return UNITS[path], text
    m = _UNIT_LISTS.match(text)
    if m and all(part.strip() in _UNITS for part in m.group(1).split(",")):
        return m.group(0), text[m.end():].strip(" ;,")
    for m in re.finditer(r"\[([^\]]+)\]", text):
        if all(part.strip() in _UNITS for part in m.group(1).split(",")):
            return m.group(0), text
    if text.startswith("relative δ"):
        return "1 (relative)", text
    for unit in _UNITS:
        if text == unit:
            return unit, ""
        for sep in (" ", ";", ","):
            if text.startswith(unit + sep):
                return unit, text[len(unit):].strip(" ;,")
        if text.endswith(", " + unit):
            return unit, text[: -len(unit) - 2]
    for unit in _UNITS:  # "MuJoCo time step in s; ...", "..., m/s: traction lost", "..., kg·m²; none = ..."
        if re.search(rf"(?:, | in ){re.escape(unit)}(?=$|[;:,) ])", text):
            return unit, text
    return "—", text


def _default(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        value = field.default_factory()
    else:
        value = field.default
    if isinstance(value, BaseModel):
        return "(table)"
    if value is None:
        return "unset"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, tuple):
        value = list(value)
    return f"`{value!r}`".replace("'", '"')


def _models_of(annotation) -> list[type[BaseModel]]:
    annotation, _ = _strip(annotation)
    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return [annotation]
    out = []
    for arg in typing.get_args(annotation):
        out += _models_of(arg)
    return out


def _doc(model: type[BaseModel]) -> str:
    return inspect.cleandoc(model.__doc__ or "").split("\n\n")[0].replace("\n", " ")


def _section(model: type[BaseModel], path: str, heading: str, lines: list[str], tables: list,
             fields: dict[str, FieldInfo] | None = None) -> None:
    rows = []
    for name, field in (model.model_fields if fields is None else fields).items():
        key = f"{path}.{name}" if path else name
        models = _models_of(field.annotation)
        unit, text = _unit(key, field.description or "")
        rules = _rule_texts(field.metadata) + _item_rules(field.annotation)
        shared = any(type(m).__name__ == "BeforeValidator" for m in field.metadata)
        type_name = _type_name(field.annotation)
        if shared and models:  # [lo, hi] shorthand for a distribution table
            type_name = "[float, float] or table" + (" or none" if "none" in type_name else "")
        if models and len(models) == 1 and not shared and type_name.startswith("table"):
            text = (text + "; " if text else "") + f"see [`[{key}]`](#{_anchor(key)})"
            tables.append((models[0], key))
        elif models and len(models) > 1 and typing.get_origin(_strip(field.annotation)[0]) is list:
            text = (text + "; " if text else "") + f"one table per entry, see [`[[{key}]]`](#{_anchor(key)})"
            tables.append((models, key))
        elif models and len(models) > 1:  # one table whose `kind` picks its form
            text = (text + "; " if text else "") + f"see [`[{key}]`](#{_anchor(key)})"
            tables.append((tuple(models), key))
        elif models:  # shared tables (a distribution of [uncertainty])
            text = (text + "; " if text else "") + f"see [{models[0].__name__}](#{_anchor(models[0].__name__)})"
            if models[0] not in [t[0] for t in tables]:
                tables.append((models[0], models[0].__name__))
        if (field.json_schema_extra or {}).get("structural"):
            text = (text + "; " if text else "") + STRUCTURAL_NOTE
        bounds = "; ".join(dict.fromkeys(rules)) or "—"
        cells = [f"`{name}`", type_name, unit, _default(field), bounds, text.replace("|", r"\|")]
        rows.append("| " + " | ".join(cells) + " |")
    intro = [_doc(model), ""] if _doc(model) else []
    lines += [heading, "", *intro, "| key | type | unit | default | bounds | meaning |",
              "|---|---|---|---|---|---|", *rows, ""]


#: What the meaning column says of a field marked fosmc.config.STRUCTURAL.
STRUCTURAL_NOTE = "*structural*"


def _gain_section_fields() -> dict[str, FieldInfo]:
    """The top-level rows of the declared gain sections, each naming the controllers that declare it."""
    from fosmc.config import gain_sections
    from fosmc.controllers import CONTROLLERS

    rows = {}
    for section, model in gain_sections().items():
        owners = ", ".join(f"`{spec.name}`" for spec in CONTROLLERS.values() if spec.section == section)
        rows[section] = FieldInfo(annotation=model, default_factory=model, description=f"gains of {owners}")
    return rows


def _anchor(path: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", path.lower()).strip("-")


def render() -> str:
    """The page's Markdown."""
    from fosmc.config import Scenario

    lines = [
        "# Scenario reference",
        "",
        "<!-- Generated by tools/gen_scenario_reference.py from fosmc.config; do not edit by hand. -->",
        "",
        "Every key a scenario TOML may hold, with its type, unit, default and bounds. Unknown keys are errors; "
        "a value out of bounds is an error naming its dotted path (``controller.alpha``), the same path "
        "`--set PATH=VALUE` and `--grid PATH=...` take. `fosmc scenarios show paper` prints a complete, "
        "commented example; `fosmc scenarios show paper --resolved` prints every key with the defaults filled in.",
        "",
        "Pairs such as `[m, rad]` hold one value per channel of χ = [y, Θ]; triples `[N, N, N·m]` one per "
        "coordinate of q = [x, y, Θ].",
        "",
        "A physical value has a *plausible* range besides its bounds, given with its reason in the meaning column. "
        "A value outside it is refused, naming the field, unless the top-level list `allow_implausible` names the "
        "field's path (`allow_implausible = [\"robot.inertia\"]`); the bounds hold whatever it says.",
        "",
        "A key marked *structural* shapes the computation, so every run of a batch must give it the same value "
        "(runs that differ in one are simulated in separate batches); every other value may differ run by run. "
        "The controllers' gain sections (`[controller]`, `[ntsmc]`, a plug-in's) are declared by the controllers "
        "themselves.",
        "",
    ]
    tables: list = []
    top = {**Scenario.model_fields, **_gain_section_fields()}
    _section(Scenario, "", "## Top level { #top-level }", lines, tables, top)
    done = set()
    while tables:
        model, key = tables.pop(0)
        if key in done:
            continue
        done.add(key)
        if isinstance(model, tuple):  # one discriminated table: one section per kind
            lines += [f"## `[{key}]` {{ #{_anchor(key)} }}", "", f"A table whose `kind` picks one of the "
                      f"{len(model)} forms below.", ""]
            for kind in model:
                tag = typing.get_args(kind.model_fields["kind"].annotation)[0]
                _section(kind, key, f"### `kind = \"{tag}\"`", lines, tables)
            continue
        if isinstance(model, list):  # a discriminated list of tables: one section per kind
            lines += [f"## `[[{key}]]` {{ #{_anchor(key)} }}", "", f"An array of tables; each entry's `kind` picks one of the "
                      f"{len(model)} forms below.", ""]
            for kind in model:
                tag = typing.get_args(kind.model_fields["kind"].annotation)[0]
                _section(kind, f"{key}.{tag}", f"### `kind = \"{tag}\"`", lines, tables)
            continue
        if key == model.__name__:  # a table several keys share
            _section(model, key, f"## {key} {{ #{_anchor(key)} }}", lines, tables)
            continue
        _section(model, key, f"## `[{key}]` {{ #{_anchor(key)} }}", lines, tables)
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page is not up to date")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        current = PAGE.read_text(encoding="utf-8") if PAGE.exists() else ""
        if current != text:
            print(f"{PAGE.relative_to(ROOT)} is stale: run python tools/gen_scenario_reference.py", file=sys.stderr)
            return 1
        return 0
    PAGE.parent.mkdir(parents=True, exist_ok=True)
    tmp = PAGE.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(PAGE)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
