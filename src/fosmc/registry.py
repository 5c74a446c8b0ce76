"""The controller registry: names, builders and the gain sections they declare.

A leaf module (it imports nothing of fosmc at import time), so that the scenario schema
(:mod:`fosmc.config`) can ask which controllers exist and which top-level gain tables a
scenario may carry without importing the controllers, and the controllers can declare
themselves without the schema knowing them. Every controller, shipped or plug-in, is a
:class:`ControllerSpec` added by :func:`register`:

* the shipped ones by :mod:`fosmc.controllers` when it is imported;
* plug-ins through the ``fosmc.controllers`` entry-point group (:func:`load_plugins`).

:func:`load` brings both in; the schema calls it before it reads the registry, so a scenario
naming ``"proposed"`` or carrying ``[controller]`` validates in a process that imported
nothing but :mod:`fosmc.config`. The public names live on in :mod:`fosmc.controllers`
(``fosmc.controllers.register`` is :func:`register`).
"""

from __future__ import annotations

import importlib
import sys
import warnings
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Callable

from pydantic import BaseModel

if TYPE_CHECKING:
    from fosmc.controllers.base import Controller
    from fosmc.problem import Problem

__all__ = [
    "CONTROLLERS",
    "ControllerSpec",
    "ENTRY_POINT_GROUP",
    "GAIN_SECTIONS",
    "for_task",
    "load",
    "load_plugins",
    "register",
    "register_gain_section",
    "reserve_sections",
]

#: Entry-point group through which an installed package registers controllers.
ENTRY_POINT_GROUP = "fosmc.controllers"

#: The module whose import registers the shipped controllers.
_SHIPPED = "fosmc.controllers"


@dataclass(frozen=True)
class ControllerSpec:
    """A registry entry: a name, a one-line summary and a builder from a :class:`~fosmc.problem.Problem`.

    ``build(problem)`` returns the controller for the batch of runs ``problem`` describes:
    its nominal robot, reference and control period come from the problem, its gains from
    ``problem.scenarios``.

    A controller with gains of its own declares them as ``section`` (the top-level scenario
    table, e.g. ``"my_controller"``) and ``gains`` (a pydantic model validating it; use the
    strict number types of :mod:`fosmc.config` such as ``Positive`` for the schema's error
    messages, and mark fields that fix the structure of a batch with
    :data:`fosmc.config.STRUCTURAL`). Scenarios may then carry ``[my_controller]``; the
    builder reads the validated values with ``problem.scenarios[0].gains("my_controller")``
    or, run by run, ``per_run(problem.scenarios, "my_controller.gain")``. Several controllers
    may share one section (the proposed controller and its ablations share ``[controller]``).
    """

    name: str
    summary: str
    build: Callable[["Problem"], "Controller"]
    section: str | None = None
    gains: type | None = None
    #: The task the controller solves: "chart" (the paper's χ = [y, Θ]) or "pose" (a plane path);
    #: a scenario may name only controllers of its reference's task.
    task: str = "chart"


#: Registered controllers by name.
CONTROLLERS: dict[str, ControllerSpec] = {}

#: Gain sections declared by registered controllers: top-level table name -> pydantic model.
GAIN_SECTIONS: dict[str, type[BaseModel]] = {}

# Top-level names of the fixed schema, which no gain section may take (filled by fosmc.config).
_RESERVED: set[str] = set()


def reserve_sections(names) -> None:
    """Keep the top-level names of the fixed scenario schema from being declared as gain sections."""
    taken = sorted(set(names) & set(GAIN_SECTIONS))
    if taken:
        raise ValueError(f"gain sections {taken} shadow sections of the scenario schema")
    _RESERVED.update(names)


def register_gain_section(name: str, model: type) -> None:
    """Let scenarios carry a top-level table ``[name]`` validated by ``model`` (a pydantic model).

    Called by :func:`register` for a :class:`ControllerSpec` that declares ``section`` and
    ``gains``. A name of the fixed schema, or one declared already with another model, is an
    error; declaring the same model again is not (controllers may share a section).
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a gain section name must be an identifier, got {name!r}")
    if name in _RESERVED:
        raise ValueError(f"`{name}` is a section of the scenario schema already; choose another gain section name")
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        raise TypeError(f"the gains of section {name!r} must be a pydantic model class, got {model!r}")
    if GAIN_SECTIONS.get(name, model) is not model:
        raise ValueError(f"a gain section named {name!r} is declared already")
    GAIN_SECTIONS[name] = model


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry (names are unique)."""
    if spec.name in CONTROLLERS:
        raise ValueError(f"a controller named {spec.name!r} is already registered")
    if (spec.section is None) != (spec.gains is None):
        raise ValueError(f"controller {spec.name!r}: `section` and `gains` are declared together (both or neither)")
    if spec.task not in ("chart", "pose"):
        raise ValueError(f"controller {spec.name!r}: `task` must be 'chart' or 'pose', got {spec.task!r}")
    if spec.section is not None:
        register_gain_section(spec.section, spec.gains)
    CONTROLLERS[spec.name] = spec
    return spec


def load() -> None:
    """Register the shipped controllers and the installed plug-ins (a dictionary look-up once done).

    A plug-in whose module was mid-import at that first pass registers on a later
    :func:`load_plugins`, which the schema calls when a scenario names something unknown.
    """
    global _loaded
    if not _loaded:  # import_module costs ~60 µs even when done, and every validation asks
        importlib.import_module(_SHIPPED)  # its first import registers the shipped controllers, then the plug-ins
        _loaded = True


def for_task(name: str, task: str, scenario: str = "", argument: str = "controller") -> ControllerSpec:
    """The registered controller ``name``, checked to solve ``task`` ("chart" or "pose").

    An unknown name or one of the other task is refused with a ValueError naming ``argument``
    (the parameter or option the caller took it from) and the controllers that fit.
    """
    load()
    if name not in CONTROLLERS:
        load_plugins()
    if name not in CONTROLLERS:
        raise ValueError(f"`{argument}` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    spec = CONTROLLERS[name]
    if spec.task != task:
        fits = [n for n, s in CONTROLLERS.items() if s.task == task]
        what = "a plane path in full pose (reference.kind = 'path')" if task == "pose" else "the paper's chart χ = [y, Θ]"
        where = f"scenario {scenario!r}" if scenario else "the scenario"
        raise ValueError(f"`{argument}` {name!r} solves the {spec.task} task, but {where} tracks {what}: give one of "
                         f"{', '.join(fits)}")
    return spec


#: Whether :func:`load` has imported the shipped controllers.
_loaded = False


def load_plugins() -> list[str]:
    """Register the controllers other packages declare in the ``fosmc.controllers`` entry-point group.

    A one-file controller becomes usable by name from the CLI, scenario files and spawned or
    Dask workers (each process loads the plug-ins when it first needs the registry) once its
    package declares, e.g. in ``pyproject.toml``::

        [project.entry-points."fosmc.controllers"]
        my_pid = "my_pid:SPEC"

    The object named may be a :class:`ControllerSpec`, or a callable ``build(problem) ->
    Controller`` (registered under the entry point's name, its docstring's first line as the
    summary). A plug-in that fails to load is skipped with a warning naming it; a name that
    is already registered is an error. Returns the names it registered.
    """
    added = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in CONTROLLERS and CONTROLLERS[ep.name].__dict__.get("_plugin") == ep.value:
            continue  # loaded already
        module = sys.modules.get(ep.module)
        if module is not None and getattr(getattr(module, "__spec__", None), "_initializing", False):
            # The plug-in's module is being imported right now and reached the registry on its way
            # (e.g. a worker unpickling its gain model): it registers on the next call, once loaded.
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plug-in must not break fosmc
            warnings.warn(f"controller plug-in {ep.name!r} ({ep.value}) failed to load: {exc}", RuntimeWarning,
                          stacklevel=2)
            continue
        if isinstance(obj, ControllerSpec):
            spec = obj
        elif callable(obj):
            doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()
            spec = ControllerSpec(ep.name, doc[0] if doc else f"plug-in {ep.value}", obj)
        else:
            warnings.warn(f"controller plug-in {ep.name!r} ({ep.value}) is neither a ControllerSpec nor callable",
                          RuntimeWarning, stacklevel=2)
            continue
        register(spec)
        object.__setattr__(spec, "_plugin", ep.value)
        added.append(spec.name)
    return added
