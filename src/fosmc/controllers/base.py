"""The controller contract shared by every controller, and the switching functions.

A controller works in the paper's chart χ = [y, Θ]: it reads a :class:`Measurement`
(χ, χ̇) and a reference sample (χ_d, χ̇_d, χ̈_d) and returns u ∈ ℝ², the "TᵀU" of (3.10).
The simulator turns u into wheel torques with the nominal chart, τ = (TᵀB)⁻¹ u.

Contract (what :func:`fosmc.simulate.simulate` relies on; every registered controller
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
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, NamedTuple

import numpy as np

from fosmc.trajectories import ReferenceSample

__all__ = ["Controller", "ControllerState", "Measurement", "switching_function", "stack_pairs"]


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
