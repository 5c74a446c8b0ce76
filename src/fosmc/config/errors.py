"""Error text: a pydantic validation error read as one line per field, named by its dotted path.

``describe`` turns each error into e.g. ``"`controller.alpha` must lie in (0, 1), got 1.2"``, with a
"did you mean" hint for an unknown key; :func:`raise_readable` raises them as one :class:`ScenarioError`.
"""

from __future__ import annotations

import difflib
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

from fosmc import registry
from fosmc.config.rules import MAX_DEPTH, ScenarioError

__all__ = ["describe", "raise_readable", "error_details", "too_deep"]


def _path(loc, model: type[BaseModel]) -> str:
    """The dotted path of a pydantic error location, without the tag pydantic inserts for a discriminated union."""
    parts: list[str] = []
    current: Any = model
    annotation = None
    sections = _sections_of(model)
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts.append(str(item))
            continue
        member = _tagged_member(annotation, item) if annotation is not None else None
        if member is not None:  # `disturbance.terms.0.sinusoid.amplitude` reads `disturbance.terms.0.amplitude`
            current, annotation = member, None
            continue
        parts.append(str(item))
        fields = getattr(current, "model_fields", None) or {}
        if i == 0 and item in sections and item not in fields:
            current, annotation = sections[item], None
        elif item in fields:
            annotation = fields[item].annotation
            current = _first_model(annotation)
        else:
            current, annotation = None, None
    return ".".join(parts)


def _sections_of(model: type[BaseModel]) -> dict:
    """The declared gain sections, if ``model`` takes them as top-level tables (the scenario does)."""
    return registry.GAIN_SECTIONS if getattr(model, "takes_gain_sections", False) else {}


def _known_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    """Field names valid at the parent of ``loc`` (for 'did you mean' hints)."""
    current: Any = model
    sections = _sections_of(model)
    if len(loc) > 1 and loc[0] in sections:
        current, loc = sections[loc[0]], loc[1:]
    elif sections and len(loc) == 1:
        return list(model.model_fields) + list(sections)
    annotation = None
    for item in loc[:-1]:
        if isinstance(item, int) or current is None:
            continue
        fields = getattr(current, "model_fields", None)
        member = _tagged_member(annotation, item)
        if member is not None:  # the tag pydantic puts in the location of a discriminated union
            current = member
            continue
        if fields is None or item not in fields:
            return []
        annotation = fields[item].annotation
        current = _first_model(annotation)
    return list(getattr(current, "model_fields", {}) or [])


def _tagged_member(annotation, tag):
    """The model of a discriminated union whose ``kind`` is the literal ``tag``, or None."""
    for arg in typing.get_args(annotation) or ():
        if isinstance(arg, type) and issubclass(arg, BaseModel) and "kind" in arg.model_fields:
            if typing.get_args(arg.model_fields["kind"].annotation) == (tag,):
                return arg
        else:
            found = _tagged_member(arg, tag)
            if found is not None:
                return found
    return None


def _first_model(annotation):
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _first_model(arg)
        if found is not None:
            return found
    return None


def _short(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a bad value may be a huge or deeply nested list)."""
    try:
        text = repr(value)
    except RecursionError:  # pragma: no cover - nesting is bounded by MAX_DEPTH before validation
        text = f"<{type(value).__name__} nested too deeply to show>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def describe(error: dict, model: type[BaseModel]) -> str:
    """One line for one pydantic error of ``model``: the field's dotted path, what it must be, the bad value."""
    path = _path(error["loc"], model) or "scenario"
    kind = error["type"]
    value = error.get("input")
    if kind == "extra_forbidden":
        known = _known_keys(model, tuple(x for x in error["loc"]))
        hint = difflib.get_close_matches(str(error["loc"][-1]), known, n=1)
        tip = f"; did you mean `{hint[0]}`?" if hint else (f"; known keys: {', '.join(known)}" if known else "")
        return f"`{path}` is not a known key{tip}"
    if kind == "missing":
        return f"`{path}` is required"
    message = error["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix):]
    if message.startswith("`"):
        # A model-level rule names its fields itself; say which table it is about if it does not.
        where = _path(error["loc"], model)
        return message if not where or message.startswith(f"`{where}") else f"`{where}`: {message}"
    if kind in ("float_type", "int_type", "float_parsing", "int_parsing", "int_from_float") and isinstance(value, (bool, str)):
        what = "a number" if kind.startswith("float") else "an integer"
        why = "true/false is not a number" if isinstance(value, bool) else "text is not a number; drop the quotes"
        return f"`{path}` must be {what} ({why}), got {_short(value)}"
    if kind == "literal_error":
        message = message.replace("Input should be", "must be")
    elif message.startswith("Input should be"):
        message = "must be" + message[len("Input should be"):]
    return f"`{path}` {message}, got {_short(value)}"


def raise_readable(exc: ValidationError, model: type[BaseModel], source: str) -> None:
    """Raise :class:`ScenarioError` with one :func:`describe` line per error of ``exc``."""
    lines = [describe(err, model) for err in exc.errors()]
    head = f"invalid scenario{f' {source}' if source else ''}:"
    raise ScenarioError(head + "\n  " + "\n  ".join(lines) if len(lines) > 1 else f"{head} {lines[0]}") from None



def error_details(errors, prefix: tuple = ()) -> list[dict]:
    """pydantic error dicts with ``prefix`` put before each location (to merge a gain section's errors)."""
    out = []
    for e in errors:
        d = {"type": e["type"], "loc": prefix + tuple(e["loc"]), "input": e.get("input")}
        if "ctx" in e:
            d["ctx"] = e["ctx"]
        out.append(d)
    return out


def too_deep(source: str) -> None:
    """Raise the error of a scenario that nests deeper than :data:`~fosmc.config.rules.MAX_DEPTH`."""
    raise ScenarioError(f"invalid scenario{f' {source}' if source else ''}: tables and arrays nest more than "
                        f"{MAX_DEPTH} levels deep (the schema needs 4)")
