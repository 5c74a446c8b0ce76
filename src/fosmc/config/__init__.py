"""Scenarios: the TOML schema, validated by pydantic, immutable once built.

A scenario says everything a run needs: the robot the controllers know (``[robot]``) and
how the true plant differs from it (``[mismatch]``, ``[friction]``), the reference, the
initial errors, the disturbance, sensor noise, the actuator limit, the time grid and the
gains of every controller. Unknown keys and out-of-range values are errors whose message
names the field by its dotted path and shows the bad value::

    `controller.alpha` must lie in (0, 1), got 1.2

Shipped scenarios live in ``fosmc/scenarios/*.toml`` and are reachable by name
(``load_scenario("paper")``).

Physical fields (:func:`physical`) carry a *plausible* range besides their hard rule: a wheel
radius of 1e6 m is finite and positive, but not a robot. A value outside it is refused with
the range and its reason, unless the top-level list ``allow_implausible`` names the field's
path: the opt-out is per field, so leaving one range on purpose keeps every other check.
User-written text is bounded (``name`` at most :data:`MAX_NAME` printable characters: it
titles tables and figures), and so is ``seed`` (what every output writer stores).

The controllers' gains are not part of this schema: every controller, shipped or plug-in,
declares its own gain section with its registry entry (``ControllerSpec(section=...,
gains=Model)``, kept by the leaf module :mod:`fosmc.registry`), and a scenario may carry that
top-level table (``[controller]`` for the proposed family, ``[ntsmc]``, ``[my_controller]``),
validated by ``Model`` with errors naming the field like the rest of the schema. Read it as
an attribute (``scenario.controller``), with :meth:`Scenario.gains` or a dotted path
(``get_path(s, "controller.alpha")``). This package never imports the controllers: it asks the
registry, which loads them when a scenario is first validated.

Fields marked :data:`STRUCTURAL` fix the structure of a batch: every run of a batch must agree
on them (:func:`structural_paths` lists them, for the fixed schema and every declared gain
section); every other value may differ run by run.

The package, one idea per module: :mod:`~fosmc.config.rules` (number types, checks, plausible
ranges, limits), :mod:`~fosmc.config.schema` (the tables and :class:`Scenario`),
:mod:`~fosmc.config.errors` (error text), :mod:`~fosmc.config.loading` (files and shipped
names), :mod:`~fosmc.config.paths` (dotted paths and overrides), :mod:`~fosmc.config.toml_writer`.
Everything public is importable from ``fosmc.config``.
"""

from fosmc.config import rules, schema
from fosmc.config.errors import describe, error_details, raise_readable
from fosmc.config.loading import load_scenario, parse_scenario, shipped_scenarios
from fosmc.config.paths import apply_overrides, get_path, per_run
from fosmc.config.rules import (MAX_DEPTH, MAX_ENGINE_SUBSTEPS, MAX_NAME, MAX_SEED, MAX_STEPS, MAX_TEXT, STRUCTURAL,
                                Finite, FinitePair, FiniteTriple, Fraction, Integer, NonNegative, NonNegativePair,
                                NonNegativeTriple, Number, Positive, PositivePair, RelativeError, ScenarioError,
                                Settings, is_finite, nesting_depth, physical, rule)
from fosmc.config.schema import *  # noqa: F403  (the tables; schema.__all__)
from fosmc.config.schema import (Scenario, gain_sections, plausible_fields, plausible_paths, structural_fields,
                                 structural_paths)
from fosmc.config.toml_writer import to_toml
from fosmc.registry import register_gain_section  # re-exported: its public home before fosmc.registry

__all__ = list(dict.fromkeys([
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "shipped_scenarios",
    "apply_overrides",
    "get_path",
    "per_run",
    "gain_sections",
    "physical",
    "plausible_fields",
    "plausible_paths",
    "register_gain_section",
    "STRUCTURAL",
    "structural_fields",
    "structural_paths",
    "to_toml",
    "describe",
    "error_details",
    "raise_readable",
    *rules.__all__,
    *schema.__all__,
]))
