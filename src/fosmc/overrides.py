"""Scenario fields from the command line, shipped scenario texts, and tuned gains as TOML.

Three small tools around :mod:`fosmc.config`, used by the ``fosmc`` command line and
usable from Python:

* :func:`parse_set` / :func:`apply_sets`: ``--set PATH=VALUE`` overrides one field of a
  scenario. ``VALUE`` is read as a TOML value (``0.3``, ``[46.5, 35.3]``, ``"rk45"``,
  ``{kind = "constant", ...}``); a bare word that is not TOML (``rk45``, ``caputo``) is taken
  as a string, so the shell needs no quotes for the common case. The changed scenario is
  validated exactly as a file is, and every error names the path.
* :func:`shipped_text`: the TOML text of a shipped scenario, comments included
  (``fosmc scenarios show NAME``).
* :func:`tuned_toml`: the outcome of :func:`fosmc.experiments.tuning.tune` as TOML that a
  scenario file accepts as is (whole tables, whole pairs), instead of dotted paths.
"""

from __future__ import annotations

import math
import re
import tomllib
from importlib import resources
from typing import Any, Iterable, Mapping

from fosmc.config import Scenario, ScenarioError, apply_overrides, get_path, shipped_scenarios

__all__ = ["parse_set", "parse_sets", "apply_sets", "apply_settings", "copy_text", "shipped_text", "tuned_toml",
           "toml_value"]

_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")
_BARE_WORD = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


def parse_set(spec: str) -> tuple[str, Any]:
    """Split ``PATH=VALUE`` and read VALUE as a TOML value.

    Parameters
    ----------
    spec : str
        e.g. ``"controller.alpha=0.5"``, ``"controller.A=[40, 30]"``, ``"time.integrator=rk45"``.

    Returns
    -------
    path : str
        The dotted path.
    value
        The parsed value (a bare word that is not TOML becomes a string).

    Raises
    ------
    ScenarioError
        If there is no ``=``, the path is not a dotted name, or VALUE is not a TOML value;
        the message names the option and the path.
    """
    if "=" not in spec:
        raise ScenarioError(f'"--set {spec}" must be PATH=VALUE, e.g. --set controller.alpha=0.5')
    path, _, text = spec.partition("=")
    path, text = path.strip(), text.strip()
    if not _PATH.match(path):
        raise ScenarioError(f'"--set {spec}": {path!r} is not a dotted path such as controller.alpha')
    if not text:
        raise ScenarioError(f"`--set {path}`: no value after '='")
    try:
        value = tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError as exc:
        if _BARE_WORD.match(text) and text not in ("true", "false", "inf", "nan"):
            return path, text  # rk45, caputo, sinusoid: a string without quotes
        raise ScenarioError(f"`--set {path}`: {text!r} is not a TOML value ({exc}); strings with spaces or "
                            "punctuation need quotes, e.g. --set 'name=\"my run\"'") from None
    return path, value


def parse_sets(specs: Iterable[str]) -> dict[str, Any]:
    """Every ``PATH=VALUE`` of ``specs`` as a {path: value} dict, each path given once.

    Raises
    ------
    ScenarioError
        For a malformed spec, a path given twice, or two paths of which one lies inside the
        other (``controller.A=[1, 2]`` with ``controller.A.0=3``: which would win is not obvious).
    """
    overrides: dict[str, Any] = {}
    for spec in specs:
        path, value = parse_set(spec)
        if path in overrides:
            raise ScenarioError(f"`--set {path}` is given more than once")
        for other in overrides:
            if path.startswith(other + ".") or other.startswith(path + "."):
                outer, inner = sorted((path, other), key=len)
                raise ScenarioError(f"`--set {inner}` lies inside `--set {outer}`, also given; give one of them")
        overrides[path] = value
    return overrides


def _merged(scenario: Scenario, path: str, value: Any) -> dict[str, Any]:
    """A table value for a table the scenario has, as one override per key: the other keys are kept."""
    if not isinstance(value, Mapping):
        return {path: value}
    try:
        current = get_path(scenario, path)
    except ScenarioError:  # not a field: apply_overrides names it
        return {path: value}
    if not isinstance(current, Mapping):  # an unset table (None) or a value: set as given
        return {path: value}
    if "kind" in value and value["kind"] != current.get("kind"):  # another kind of table: its keys, not a merge
        return {path: value}
    out: dict[str, Any] = {}
    for key, item in value.items():
        out.update(_merged(scenario, f"{path}.{key}", item) if key in current else {f"{path}.{key}": item})
    return out


def apply_settings(scenario: Scenario, settings: Mapping[str, Any]) -> Scenario:
    """``scenario`` with the {path: value} ``settings`` applied, validated again.

    A table given whole (``controller.network={nodes = 5}``) is merged into the scenario's
    table: the keys it names change, the others keep their values (they are not reset to
    the defaults); a table of another ``kind`` (``reference.path={kind = "lemniscate"}`` on a
    circle) replaces it, its omitted keys taking their defaults. A list (``disturbance.terms``)
    is replaced as a whole.

    Raises
    ------
    ScenarioError
        For an unknown path (with a "did you mean" hint) or a value the schema rejects; the
        message names the path and the value.
    """
    overrides: dict[str, Any] = {}
    for path, value in settings.items():
        overrides.update(_merged(scenario, path, value))
    if not overrides:
        return scenario
    try:
        return apply_overrides(scenario, overrides)
    except ScenarioError as exc:
        text = str(exc).replace("invalid scenario (with overrides)", "invalid scenario (with --set)")
        raise ScenarioError(text) from None


def apply_sets(scenario: Scenario, specs: Iterable[str]) -> Scenario:
    """``scenario`` with every ``PATH=VALUE`` of ``specs`` applied (:func:`parse_sets`, :func:`apply_settings`).

    The specs are applied together (a pair may be given whole, ``controller.A=[1, 2]``, or
    one entry, ``controller.A.0=1``, not both).

    Raises
    ------
    ScenarioError
        For a malformed spec, a path given twice or inside another, an unknown path or a
        value the schema rejects; the message names the path and the value.
    """
    return apply_settings(scenario, parse_sets(specs))


def shipped_text(name: str) -> str:
    """The TOML text of the shipped scenario ``name``, comments included.

    Raises
    ------
    ScenarioError
        If no shipped scenario has that name (the message lists them).
    """
    candidate = resources.files("fosmc") / "scenarios" / f"{name}.toml"
    if not _BARE_WORD.match(name) or not candidate.is_file():
        raise ScenarioError(f"`scenario` {name!r} is not a shipped scenario; shipped: {', '.join(shipped_scenarios())}")
    return candidate.read_text(encoding="utf-8")


def copy_text(name: str) -> str:
    """:func:`shipped_text` to be copied (``fosmc scenarios show NAME > mine.toml``): the ``name`` line says to rename it.

    Left as it is, the copy is named after its file (:func:`fosmc.config.load_scenario`).
    """
    text = shipped_text(name)
    line = f'name = "{name}"'
    note = ("  # rename me: results are titled by this name (a copy that keeps it is titled by its file name, "
            "e.g. mine.toml -> mine)")
    return re.sub(rf"^{re.escape(line)}[ \t]*$", lambda m: line + note, text, count=1, flags=re.MULTILINE)


# ---------------------------------------------------------------------------- TOML out
def toml_value(value: Any) -> str:
    """One value as TOML text: floats keep a decimal point, so a float field reads back as a float."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write the non-finite value {value!r} as a scenario value")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items() if v is not None) + "}"
    raise TypeError(f"cannot write {type(value).__name__} as a TOML value")


def _round(value: Any, digits: int | None) -> Any:
    if isinstance(value, float) and digits:
        return float(f"{value:.{digits}g}")
    if isinstance(value, list):
        return [_round(v, digits) for v in value]
    return value


def tuned_toml(scenario: Scenario, best: Mapping[str, Any], *, digits: int | None = 3) -> str:
    """Tuned values as TOML tables that a scenario file accepts as is.

    ``best`` maps dotted paths (``controller.A.0``, ``ntsmc.p``) to values, as
    :class:`fosmc.experiments.tuning.TuningResult` gives them. A path into a pair
    (``controller.A.0``) is written as the whole pair, the other entry taken from the tuned
    scenario, so the output is ``A = [46.5, 35.3]`` under ``[controller]`` rather than the
    dotted ``controller.A.0 = 46.5`` that TOML would read as a table.

    Parameters
    ----------
    scenario : Scenario
        The scenario that was tuned (supplies the untuned entry of a pair).
    best : mapping
        Dotted path -> tuned value.
    digits : int or None
        Significant digits of each float (None or 0: full precision).

    Returns
    -------
    str
        TOML text: one ``[table]`` per section touched, keys in the order first seen.
    """
    tuned = apply_overrides(scenario, dict(best))
    tables: dict[str, dict[str, Any]] = {}
    for path in best:
        parts = path.split(".")
        if parts[-1].isdigit():
            parts = parts[:-1]  # one entry of a list: write the whole list
        if len(parts) < 2:
            raise ValueError(f"`{path}` is not inside a table; tuned_toml writes [table] sections only")
        table, key = ".".join(parts[:-1]), parts[-1]
        tables.setdefault(table, {})[key] = _round(get_path(tuned, ".".join(parts)), digits)
    lines = []
    for table, values in tables.items():
        lines.append(f"[{table}]")
        lines.extend(f"{key} = {toml_value(value)}" for key, value in values.items())
        lines.append("")
    return "\n".join(lines)
