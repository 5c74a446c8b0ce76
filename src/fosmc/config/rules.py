"""Value rules of the scenario schema: the number types, their checks, physical ranges, limits.

Every table of the schema (:mod:`fosmc.config.schema`) and every controller's gain section
(``fosmc/controllers/gains.py``) is built from these pieces; a plug-in's gain model may use them too.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict

__all__ = ["ScenarioError", "rule", "is_finite", "Settings", "physical", "nesting_depth", "Number", "Integer", "Finite",
           "Positive", "NonNegative", "Fraction", "RelativeError", "PositivePair", "NonNegativePair", "FinitePair",
           "FiniteTriple", "NonNegativeTriple", "MAX_STEPS", "MAX_ENGINE_SUBSTEPS", "MAX_DEPTH", "STRUCTURAL",
           "MAX_SEED", "MAX_NAME", "MAX_TEXT"]


class ScenarioError(ValueError):
    """A scenario that cannot be used, with one line per problem naming the field and value."""


# ---------------------------------------------------------------------------- value rules
def rule(test, text):
    """``AfterValidator`` that refuses a value (each entry of a pair) for which ``test`` is false, saying ``text``."""
    def check(value):
        values = value if isinstance(value, (tuple, list)) else (value,)
        for v in values:
            if v is None or not test(v):
                raise ValueError(text)
        return value

    return AfterValidator(check)


def is_finite(v) -> bool:
    return math.isfinite(v)


#: A number: an int or a float, never a bool or a string ("0.5" and true are errors, not 0.5 and 1.0).
Number = Annotated[float, Strict()]
#: An integer: never a bool, a float or a string.
Integer = Annotated[int, Strict()]

Finite = Annotated[Number, rule(is_finite, "must be finite")]
Positive = Annotated[Number, rule(lambda v: is_finite(v) and v > 0, "must be > 0")]
NonNegative = Annotated[Number, rule(lambda v: is_finite(v) and v >= 0, "must be >= 0")]
Fraction = Annotated[Number, rule(lambda v: 0 < v < 1, "must lie in (0, 1)")]
RelativeError = Annotated[Number, rule(lambda v: is_finite(v) and v > -1, "must be > -1 (true = nominal × (1 + δ))")]
PositivePair = Annotated[tuple[Number, Number], rule(lambda v: is_finite(v) and v > 0, "must be > 0 in both channels")]
NonNegativePair = Annotated[tuple[Number, Number], rule(lambda v: is_finite(v) and v >= 0, "must be >= 0 in both channels")]
FinitePair = Annotated[tuple[Number, Number], rule(is_finite, "must be finite")]
FiniteTriple = Annotated[tuple[Number, Number, Number], rule(is_finite, "must be finite")]
NonNegativeTriple = Annotated[tuple[Number, Number, Number], rule(lambda v: is_finite(v) and v >= 0, "must be >= 0")]


#: Most control periods a scenario may ask for (10⁹: a day of compute per run at today's speed).
MAX_STEPS = 10**9
#: Most physics-engine steps per control period (``time.step / plant.timestep``).
MAX_ENGINE_SUBSTEPS = 10_000
#: Deepest nesting of tables and arrays a scenario file may have (the schema needs 4).
MAX_DEPTH = 32

#: ``Field(..., json_schema_extra=STRUCTURAL)`` marks a field every run of a batch must share:
#: it shapes the computation (a time grid, a network layout), so it cannot vary along the batch axis.
STRUCTURAL = {"structural": True}

#: Largest seed: 2⁶³ − 1, what every writer of a study's table stores (Parquet's int64 among them).
MAX_SEED = 2**63 - 1
#: Longest ``name`` of a scenario (it titles tables and figures) and longest other text field.
MAX_NAME = 100
MAX_TEXT = 4000


def _range_text(plausible) -> str:
    pairs = plausible if isinstance(plausible[0], (list, tuple)) else [plausible]
    return " and ".join(f"[{lo:g}, {hi:g}]" for lo, hi in pairs)


def physical(default: Any = ..., description: str = "", *, plausible, why: str, **kwargs) -> Any:
    """``Field`` of a physical quantity: ``plausible`` = (lo, hi), or one (lo, hi) per entry of a pair or triple.

    A value outside the plausible range is refused (naming the field, the range and ``why``)
    unless the scenario lists the field's path in its top-level ``allow_implausible``; the
    field's own rule (finite, > 0, ...) holds in any case. The range and its reason are
    appended to the description, so the scenario reference shows them.
    """
    extra = {**(kwargs.pop("json_schema_extra", None) or {}), "plausible": plausible, "plausible_why": why}
    text = f"{description}; " if description else ""
    return Field(default, description=f"{text}plausible {_range_text(plausible)}: {why}", json_schema_extra=extra,
                 **kwargs)


class Settings(BaseModel):
    """Base of every table: unknown keys are errors, values frozen, defaults validated too."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)




def nesting_depth(data, limit: int) -> int:
    """Nesting depth of tables and arrays in ``data`` (iterative; stops counting past ``limit``)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, (dict, list, tuple)):
            deepest = max(deepest, depth)
            if depth > limit:
                return depth
            stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, dict) else node))
    return deepest
