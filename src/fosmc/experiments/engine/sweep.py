"""Parameter grids: ``--grid PATH=SPEC`` parsed, checked against the schema, expanded.

A grid axis names any scenario field by its dotted path (as :func:`fosmc.config.get_path`
reads it) and gives its values in one of three forms:

=========================  ==========================================================
``PATH=lo:hi:n``           ``n >= 2`` evenly spaced numbers from lo to hi, both included
                           (rounded to 15 significant digits, so 0.1:0.9:9 is 0.1, 0.2, ...)
``PATH=lo:hi:n:log``       ``n >= 2`` log-spaced numbers (lo, hi > 0), both included
``PATH=a,b,c``             a list: numbers, ``true``/``false``, ``none`` or words (``sign``)
``PATH=value``             a single value
=========================  ==========================================================

Several axes make a Cartesian product; the first axis varies slowest, and grid points are
numbered 0, 1, ... in that order. Values are typed after the field's current value: an
integer field gets integers (``controller.network.nodes=5:25:5``), a text field keeps text,
a number field gets floats. A list-valued field is swept one entry at a time
(``controller.A.0=1:4:4``).

**Validation before anything runs.** :func:`parse_grid` rejects malformed specs and unknown
paths; :func:`grid_scenarios` applies every combination with
:func:`fosmc.config.apply_overrides` and raises :class:`fosmc.config.ScenarioError` naming
the point, the path and the bad value for the first combination that is not a valid
scenario. Structural fields (``controller.alpha``, ``controller.derivative.method``, ...)
need no special care: points whose :func:`fosmc.problem.batch_key` differs are simulated in
different batches.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from fosmc.config import Scenario, ScenarioError, apply_overrides, get_path

__all__ = ["GridAxis", "grid_points", "grid_scenarios", "parse_grid"]

_FORMS = "path=lo:hi:n, path=lo:hi:n:log, path=a,b,... or path=value"
_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")
#: Most values one ``lo:hi:n`` axis may have.
MAX_AXIS = 10**6
#: Fields a grid may not set (the command line has its own option for them).
_FORBIDDEN = {"controllers": "choose controllers with --controller"}


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` option: a dotted path and its values (JSON-compatible scalars)."""

    path: str
    values: tuple
    spec: str

    def to_dict(self) -> dict:
        return {"path": self.path, "values": list(self.values), "spec": self.spec}


def _malformed(spec: str, why: str) -> ScenarioError:
    return ScenarioError(f'"--grid {spec}" is not {_FORMS}: {why}')


def _number(token: str, spec: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise _malformed(spec, f"{what} {token!r} is not a number") from None
    if not math.isfinite(value):
        raise _malformed(spec, f"{what} {token!r} is not finite")
    return value


def _typed(token: str, current: Any):
    """``token`` as the type of the field's current value (text stays text)."""
    word = token.strip()
    if isinstance(current, bool):
        low = word.lower()
        return {"true": True, "false": False}.get(low, word)
    if isinstance(current, str):
        return word
    low = word.lower()
    if low in ("none", "null"):
        return None  # an optional field switched off (validation rejects it where that is not allowed)
    try:
        number = float(word)
    except ValueError:
        return {"true": True, "false": False}.get(low, word)
    if isinstance(current, int) and number.is_integer() and re.fullmatch(r"[+-]?\d+(\.0*)?", word):
        return int(number)
    if current is None and re.fullmatch(r"[+-]?\d+", word):
        return int(word)
    return number


def _as_field_type(value: float, current: Any):
    if isinstance(current, int) and not isinstance(current, bool) and float(value).is_integer():
        return int(value)
    return float(value)


def parse_grid(spec: str, base: Scenario) -> GridAxis:
    """Parse one ``PATH=SPEC`` option against ``base`` (see the module docstring).

    Raises
    ------
    ScenarioError
        For a malformed spec, e.g. ``"--grid controller.alpha=0.1:0.9" is not path=lo:hi:n, ...``,
        or a path that is not a scalar field of the scenario.
    """
    if "=" not in spec:
        raise _malformed(spec, "no '='")
    path, _, text = spec.partition("=")
    path, text = path.strip(), text.strip()
    if not path or not _PATH.match(path):
        raise _malformed(spec, f"{path!r} is not a dotted path such as controller.alpha")
    if not text:
        raise _malformed(spec, "no values after '='")
    root = path.split(".")[0]
    if root in _FORBIDDEN:
        raise ScenarioError(f"`--grid {path}`: `{root}` cannot be swept; {_FORBIDDEN[root]}")
    current = get_path(base, path)  # ScenarioError naming the path if it does not exist
    if isinstance(current, dict):
        raise ScenarioError(f"`{path}` is a table, not a value; sweep one of its fields ({', '.join(current)})")
    if isinstance(current, list):
        raise ScenarioError(f"`{path}` is a list; sweep one entry at a time, e.g. `{path}.0`")

    if ":" in text:
        parts = [p.strip() for p in text.split(":")]
        log = len(parts) == 4 and parts[3].lower() == "log"
        if len(parts) != 3 and not log:
            raise _malformed(spec, "a range is lo:hi:n or lo:hi:n:log")
        lo, hi = _number(parts[0], spec, "lo"), _number(parts[1], spec, "hi")
        if not re.fullmatch(r"\d+", parts[2]) or int(parts[2]) < 2:
            raise _malformed(spec, f"n = {parts[2]!r} must be an integer >= 2")
        n = int(parts[2])
        if n > MAX_AXIS:  # checked before linspace allocates n floats (10⁹ of them would exhaust memory)
            raise _malformed(spec, f"n = {n} is more than {MAX_AXIS} values for one axis; a study that large could "
                                   "not be planned in memory: split it into several")
        if log:
            if lo <= 0 or hi <= 0:
                raise _malformed(spec, "a log range needs lo > 0 and hi > 0")
            grid = np.geomspace(lo, hi, n)
        else:
            grid = np.linspace(lo, hi, n)
        # 15 significant digits: 0.2:0.8:4 gives 0.6 as typed, not linspace's 0.6000000000000001.
        values = tuple(_as_field_type(float(f"{v:.15g}"), current) for v in grid.tolist())
    else:
        tokens = text.split(",")
        if any(not t.strip() for t in tokens):
            raise _malformed(spec, "empty entry in the list")
        values = tuple(_typed(t, current) for t in tokens)
    if len(set(map(repr, values))) != len(values):
        raise _malformed(spec, f"repeated values {list(values)!r}")
    return GridAxis(path=path, values=values, spec=spec)


def grid_points(axes: Sequence[GridAxis]) -> list[dict[str, Any]]:
    """The Cartesian product of the axes as override dicts (first axis slowest)."""
    paths = [a.path for a in axes]
    for path in paths:
        for other in paths:
            if other.startswith(path + "."):
                raise ScenarioError(f"`--grid {other}` lies inside `--grid {path}`; give each field once")
    if len(set(paths)) != len(paths):
        dup = next(p for p in paths if paths.count(p) > 1)
        raise ScenarioError(f"`--grid {dup}` is given more than once; give each field once")
    return [dict(zip(paths, combo)) for combo in itertools.product(*(a.values for a in axes))]


def grid_scenarios(base: Scenario, axes: Sequence[GridAxis]) -> list[Scenario]:
    """Every grid point's scenario, each validated; raise on the first invalid combination."""
    out = []
    for index, overrides in enumerate(grid_points(axes)):
        try:
            out.append(apply_overrides(base, overrides))
        except ScenarioError as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in overrides.items())
            text = str(exc).replace("invalid scenario (with overrides):", "").strip()
            raise ScenarioError(f"grid point {index} ({shown}) is not a valid scenario: {text}") from None
    return out
