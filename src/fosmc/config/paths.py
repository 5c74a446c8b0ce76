"""Dotted paths into a scenario: read one (``controller.alpha``), stack one over runs, override many.

These work on any :class:`~fosmc.config.schema.Scenario` through its public methods
(``declared_gains``, ``to_dict``, ``from_dict``), so this module does not import the schema.
"""

from __future__ import annotations

import difflib
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel

from fosmc.config.errors import too_deep
from fosmc.config.rules import MAX_DEPTH, ScenarioError, nesting_depth

if TYPE_CHECKING:  # for the annotations only
    from fosmc.config.schema import Scenario

__all__ = ["get_path", "per_run", "apply_overrides"]


def _plain(value):
    """A settings value in the JSON-compatible form of :meth:`Scenario.to_dict`."""
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def get_path(scenario: "Scenario", path: str) -> Any:
    """The value at a dotted path such as ``controller.alpha`` or ``controller.A.0``.

    Tables come back as dicts and pairs as lists, as in :meth:`Scenario.to_dict`.
    """
    gains = scenario.declared_gains()
    node: Any = scenario
    for part in path.split("."):
        if node is scenario and part in gains:
            node = gains[part]
        elif isinstance(node, BaseModel):
            values = node.__dict__  # a model's field values (faster than getattr through pydantic)
            if part not in values:
                fields = list(type(node).model_fields)
                hint = difflib.get_close_matches(part, fields, n=1)
                tip = f"; did you mean `{hint[0]}`?" if hint else ""
                raise ScenarioError(f"`{path}` is not a field of the scenario{tip}")
            node = values[part]
        elif isinstance(node, (list, tuple)):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"`{path}`: {part!r} is not an index of a list of length {len(node)}")
            node = node[int(part)]
        else:
            raise ScenarioError(f"`{path}` is not a field of the scenario")
    return _plain(node)


def per_run(runs, path: str):
    """The value at ``path`` of each scenario of ``runs``, stacked along a leading batch axis (floats)."""
    return np.array([get_path(run, path) for run in runs], dtype=float)


def apply_overrides(scenario: "Scenario", overrides: dict[str, Any]) -> "Scenario":
    """A new scenario with the dotted-path fields in ``overrides`` replaced, validated again.

    Paths reach into tables and lists: ``controller.alpha``, ``controller.A.0``,
    ``disturbance.terms.1.amplitude``. A path that does not exist is an error (no new keys).
    """
    data = scenario.to_dict()  # a fresh dict: safe to edit
    for path, value in overrides.items():
        parts = path.split(".")
        node: Any = data
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"`{path}`: {part!r} is not an index of a list of length {len(node)}")
                key: Any = int(part)
            elif isinstance(node, dict):
                if part not in node:
                    hint = difflib.get_close_matches(part, list(node), n=1)
                    tip = f"; did you mean `{'.'.join(parts[:i] + [hint[0]])}`?" if hint else ""
                    raise ScenarioError(f"`{path}` is not a field of the scenario{tip}")
                key = part
            else:
                raise ScenarioError(f"`{path}`: `{'.'.join(parts[:i])}` is a value, not a table")
            if last:
                # the rest of `data` is a valid scenario's (4 levels at most): only the new value can nest deeper
                if len(parts) + nesting_depth(value, MAX_DEPTH) > MAX_DEPTH:
                    too_deep("(with overrides)")
                node[key] = value
            else:
                if node[key] is None:
                    raise ScenarioError(f"`{path}`: `{'.'.join(parts[:i + 1])}` is not set in this scenario")
                node = node[key]
    return type(scenario).from_dict(data, "(with overrides)")


