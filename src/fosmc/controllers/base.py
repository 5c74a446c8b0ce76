"""The controller contract shared by every controller, and the switching functions.

A controller works in the paper's chart χ = [y, Θ]: it reads a :class:`Measurement`
(χ, χ̇) and a reference sample (χ_d, χ̇_d, χ̈_d) and returns u ∈ ℝ², the "TᵀU" of (3.10).
The simulator turns u into wheel torques with the nominal chart, τ = (TᵀB)⁻¹ u.

Contract (what :func:`fosmc.simulation.simulate` relies on; every registered controller
passes the same contract test):

* ``init(batch, measurement, reference) -> state`` builds a fresh state for B runs from
  the first measurement and reference sample. Calling it again starts over, so a run can
  be replayed exactly: there is no hidden state outside ``state``.
* ``step(t, measurement, reference, state) -> (u, state)`` is called once per control
  period h, at t = n h, n = 0, 1, ... in order. It may update ``state`` in place (that is
  what keeps the 1 kHz loop cheap) and returns it; ``state.copy()`` checkpoints it.
  ``u`` has shape (B, 2) and is a fresh array the caller may keep.
* ``diagnostics`` names state attributes holding (B, ...) arrays that the recorder may
  save each step (``"r"``, the sliding variable, for every sliding-mode controller).
* Gains are arrays that broadcast against (B, 2): per-run gains in a batch are allowed.

Compiled controllers (:class:`CompiledController`) keep this contract and add one: a compiled
step with a fixed signature and a state of named fields, which the compiled closed loop runs
inside its sample loop at the speed of the shipped controllers (docs/design.md, "The loop").
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, NamedTuple

import numpy as np

from fosmc.trajectories import ReferenceSample

__all__ = ["Controller", "ControllerState", "CompiledController", "CompiledState", "Measurement",
           "gain_rows", "require_positive", "switching_function", "stack_pairs"]


class Measurement(NamedTuple):
    """What a controller sees at a sample: χ = [y, Θ] and χ̇ = [ẏ, Θ̇], each (B, 2).

    A named tuple: built once per control period, so it must be cheap.
    """

    chi: np.ndarray
    chi_dot: np.ndarray


class ControllerState:
    """Base of controller states: plain attributes, deep-copyable."""

    def copy(self):
        """An independent copy (checkpoint) of this state."""
        return copy.deepcopy(self)


class Controller(ABC):
    """Base class of the χ-space controllers (see the module docstring for the contract).

    Parameters
    ----------
    h : float
        Control period in s.
    """

    #: Registry name.
    name: ClassVar[str] = ""
    #: The task the controller solves: "chart" (the paper's χ = [y, Θ], u = TᵀU of (3.10)) or "pose"
    #: (a plane path in x, y, Θ, u = [F, M]; fosmc.controllers.pose).
    task: ClassVar[str] = "chart"
    #: State attributes that the recorder may save each step, each (B, ...) shaped.
    diagnostics: ClassVar[tuple[str, ...]] = ()

    def __init__(self, h: float) -> None:
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"`h` must be a positive control period in s, got {h!r}")
        self.h = float(h)

    @abstractmethod
    def init(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> ControllerState:
        """A fresh state for ``batch`` runs."""

    @abstractmethod
    def step(
        self, t: float, measurement: Measurement, reference: ReferenceSample, state: ControllerState
    ) -> tuple[np.ndarray, ControllerState]:
        """One control update: u (B, 2) and the (possibly in-place updated) state."""

    def state_bytes(self, samples: int, batch: int) -> int:
        """Bytes the state of ``batch`` runs grows to over ``samples`` samples beyond its start
        (what :func:`fosmc.memory.check_simulation` adds to the recording; default 0: a state
        of fixed size)."""
        return 0

    def describe(self) -> dict[str, Any]:
        """JSON-compatible description of this controller (name, gains, options)."""
        return {"name": self.name}


def switching_function(kind: str, boundary: float | np.ndarray = 0.05) -> Callable[[np.ndarray], np.ndarray]:
    """The switching term of a sliding-mode law.

    Parameters
    ----------
    kind : {"sign", "sat", "tanh"}
        ``sign(s)`` as the paper writes it; ``sat(s/φ)`` (linear inside the boundary layer);
        ``tanh(s/φ)``. The boundary-layer forms trade a small steady error for less chattering.
    boundary : float or array
        Boundary-layer width φ > 0 (unused by "sign"); may be (B, 1) or (B, 2) per run.

    References
    ----------
    .. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall 1991, §7.3.
    """
    if kind == "sign":
        return np.sign
    inv = 1.0 / np.asarray(boundary, dtype=float)
    if np.any(~np.isfinite(inv)) or np.any(inv <= 0):
        raise ValueError(f"`boundary` must be > 0, got {boundary!r}")
    if kind == "sat":
        return lambda s: np.clip(s * inv, -1.0, 1.0)
    if kind == "tanh":
        return lambda s: np.tanh(s * inv)
    raise ValueError(f"`kind` must be one of 'sign', 'sat', 'tanh', got {kind!r}")


def stack_pairs(values, name: str = "gain") -> np.ndarray:
    """Per-channel gains as an array broadcasting against (B, 2).

    ``values`` is one pair (shared) or a sequence of B pairs (one per run); the result is
    (1, 2) or (B, 2). ``name`` is the argument named in the error message.
    """
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"`{name}` must be a pair or a (B, 2) array of per-run pairs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {arr.tolist()}")
    if arr.shape[0] > 1 and np.all(arr == arr[0]):
        arr = arr[:1].copy()  # shared after all: keep the cheap broadcast form
    return arr


def require_positive(**values: np.ndarray) -> None:
    """Refuse any gain array with an entry ≤ 0, naming the argument (``require_positive(lam=…, k1=…)``)."""
    for label, value in values.items():
        if np.any(value <= 0):
            raise ValueError(f"`{label}` must be > 0, got {value.tolist()}")


def gain_rows(batch: int, width: int, pairs: dict, scalars: dict | None = None) -> np.ndarray:
    """The (batch, width) gain rows of a compiled step, zero where nothing is written.

    ``pairs`` maps a first column c to a pair or (B, 2) array (:func:`stack_pairs`), written into
    columns c and c + 1 of every run; ``scalars`` maps a column to one value or one per run.
    """
    g = np.zeros((batch, width))
    for column, pair in pairs.items():
        g[:, column:column + 2] = np.broadcast_to(pair, (batch, 2))
    for column, value in (scalars or {}).items():
        g[:, column] = np.broadcast_to(value, (batch,))
    return g


class CompiledState(ControllerState):
    """The state of a :class:`CompiledController` for B runs.

    Attributes
    ----------
    fields : NamedTuple
        The compiled step's state: named numpy arrays with the batch axis first (the step
        reads and writes row b) and scalars shared by the runs.
    n : int
        The next sample's index (t_n = n h).
    diag : (B, n_diag) array
        The diagnostics row of every run after the last step; each name of the controller's
        ``diagnostic_columns`` is also an attribute (``state.r``), a view of its columns.
    """

    def __init__(self, fields, batch: int, columns: dict):
        self.fields = fields
        self.n = 0
        self._columns = dict(columns)
        self.diag = np.zeros((batch, _width(columns)))

    def __getattr__(self, name):
        columns = self.__dict__.get("_columns", {})
        if name in columns:
            c = columns[name]
            return self.diag[:, c[0]:c[1]] if isinstance(c, tuple) else self.diag[:, c]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def copy(self):
        new = copy.copy(self)
        new.fields = type(self.fields)(*(copy.deepcopy(v) for v in self.fields))
        new.diag = self.diag.copy()
        return new


_KERNEL_MODULES: dict = {}


def _kernel_module(name: str):
    """``fosmc.kernels.<name>``, imported on first use (building a controller loads no kernels)."""
    module = _KERNEL_MODULES.get(name)
    if module is None:
        import importlib

        module = _KERNEL_MODULES[name] = importlib.import_module(f"fosmc.kernels.{name}")
    return module


def _width(columns: dict) -> int:
    """Length of the diagnostics row that ``columns`` (name → column or (start, stop)) describe."""
    return max([1] + [(c[1] if isinstance(c, tuple) else c + 1) for c in columns.values()])


class CompiledController(Controller):
    """A controller whose step is compiled: it runs inside the compiled closed loop.

    Contract (docs/design.md, "The loop"). A subclass sets

    * ``step_kernel``: a numba-compiled function at the top level of its module,
      ``u0, u1 = step_kernel(state, b, n, meas, ref, row, diag)`` with
      ``state`` the NamedTuple made by :meth:`kernel_state` (read and write row b of its
      arrays; nothing else is shared between samples), ``b`` the run, ``n`` the sample
      (t_n = n h), ``meas`` the task's measurement tuple (chart: ``(y, Θ, ẏ, Θ̇, sin Θ,
      cos Θ)``), ``ref[row]`` the reference sample (chart: ``[χ_d, χ̇_d, χ̈_d]``, (3, 2)),
      ``diag`` a float row (n_diag,) to write diagnostics into (recorded by name through
      ``diagnostic_columns``; a non-finite entry stops the run, as a non-finite u does),
      returning u in the task's space (chart: u = TᵀU, τ = (TᵀB)⁻¹u). Mark it
      ``@numba.njit(inline="always")`` so that the loop inlines it;
    * ``diagnostic_columns``: name → column, or (start, stop), of ``diag``;
    * :meth:`kernel_state` (the initial NamedTuple for B runs);

    and may override :meth:`before_block` (e.g. to grow a buffer before a block of samples).
    ``init``/``step`` are provided: the Python-level ``step`` calls the same compiled step,
    so a run gives the same numbers through either driver.
    """

    #: The compiled step (see the class docstring).
    step_kernel: ClassVar[Any] = None
    #: The compiled ``begin(state, b)`` whose result the step receives as its first argument,
    #: once per run and block of samples (None: the step receives the state itself).
    begin_kernel: ClassVar[Any] = None
    #: Where each diagnostic sits in the diagnostics row.
    diagnostic_columns: ClassVar[dict] = {}
    #: Modules of the task's compiled functions, by task name.
    TASK_KERNELS: ClassVar[dict] = {"chart": "fosmc.kernels.chart", "pose": "fosmc.kernels.pose"}

    @property
    def n_diag(self) -> int:
        """Length of the diagnostics row."""
        return _width(self.diagnostic_columns)

    @abstractmethod
    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample):
        """The compiled step's initial state for ``batch`` runs: a NamedTuple of arrays (B, ...) and scalars."""

    def before_block(self, state: CompiledState, n0: int, nb: int) -> None:
        """Called before the compiled loop runs samples n0 … n0 + nb − 1 (default: nothing)."""

    def kernels(self, plant: str = "fosmc.kernels.model_plant"):
        """The generated loop module of this controller (:func:`fosmc.kernels.specialise.loop_kernels`)."""
        return _kernel_module("specialise").loop_kernels(self.TASK_KERNELS[self.task], plant, type(self).step_kernel,
                                                         type(self).begin_kernel)

    def init(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> CompiledState:
        return CompiledState(self.kernel_state(batch, measurement, reference), batch, self.diagnostic_columns)

    def step(self, t: float, measurement: Measurement, reference: ReferenceSample, state: CompiledState):
        """One sample for every run through the compiled step (``step_batch`` of :meth:`kernels`).

        A Python-to-numba call costs per array it passes, so this makes two: the measurement
        and reference rows (:func:`fosmc.kernels.chart.sample_rows`), then the step."""
        chi = np.ascontiguousarray(measurement.chi, dtype=np.float64)
        B = chi.shape[0]
        meas, ref = np.empty((B, 6)), np.empty((reference.chi.shape[0], 3, 2))
        _kernel_module("chart").sample_rows(chi, np.ascontiguousarray(measurement.chi_dot, dtype=np.float64),
                                            reference.chi, reference.chi_dot, reference.chi_ddot, meas, ref)
        u, diag = np.empty((B, 2)), np.zeros(state.diag.shape)
        self.before_block(state, state.n, 1)
        self.kernels().step_batch(state.fields, state.n, meas, ref, u, diag)
        state.n += 1
        state.diag = diag
        return u, state
