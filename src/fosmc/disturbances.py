"""What the controller does not know: external disturbance τ_d(t), model mismatch, sensor noise, torque limits.

* **Disturbance τ_d(t)** (:class:`Disturbance` and its terms) is the generalised force of
  (2.1) in q-coordinates, τ_d = [d₁, d₂, d₃] (N along x, N along y, N·m about the vertical),
  entering as ``M q̈ + V q̇ + F + τ_d = B τ + Aᵀλ``: it *opposes* positive motion, and the
  plant sees its projection Sᵀτ_d = [cos Θ d₁ + sin Θ d₂, d₃]
  (:meth:`fosmc.robot.DifferentialDrive.rhs`). Terms add with ``+``. Each term is a
  deterministic function of t, because the integrator evaluates it at the RK4 stages.
* **Mismatch** (:class:`Mismatch`) turns the nominal robot a controller is designed on into
  the true plant, by relative parameter errors.
* **Sensor noise** (:class:`SensorNoise`) is added to the measured χ and χ̇ once per control step.
* **Actuator limit** (:func:`saturate`) clips the wheel torques.

Friction is *not* here: it is part of the robot, in :class:`fosmc.robot.RobotParams`
(``viscous_v``, ``viscous_omega``, ``coulomb_v``, ``coulomb_omega``, ``coulomb_smoothing``),
applied by :meth:`fosmc.robot.DifferentialDrive.friction`. Friction that the controller does
not know is a :class:`Mismatch`-style difference between the nominal and the true parameters.

Shapes put the batch axis first. A parameter shaped ``(3,)`` (or a scalar, for all three
channels) is shared by every run; ``(B, 3)`` gives one value per run. A disturbance returns
``(1, 3)`` when shared, broadcasting against ``(B, 3)``, and ``(B, 3)`` otherwise. Returned
arrays may be shared between calls and read-only: do not modify them in place.

**Seeds.** A random term takes ``seed`` as an int, a ``(B,)`` array of ints, or a sequence of
:class:`numpy.random.SeedSequence`; each run gets its own generator, so the signal a run sees
depends only on its own seed, never on the other runs in its batch:

* a ``(B,)`` array: run b uses ``numpy.random.default_rng(seed[b])``;
* an int with no batch (everything shared): one stream ``default_rng(seed)`` shared by all runs;
* an int with a batch of B runs: run b uses child b of ``SeedSequence(seed).spawn(B)``, that is
  ``SeedSequence(seed, spawn_key=(b,))`` — independent streams that never overlap those of
  another int seed. To replay run b alone, pass ``seed=[np.random.SeedSequence(seed, spawn_key=(b,))]``.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots
   via H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling
   and Control 5(1):121–130, 2025, eq. (2.1) and Property 2 (‖τ̄_d‖ ≤ g₃ with g₃ ∈ L²).
.. [2] R. Pintelon, J. Schoukens, *System Identification: A Frequency Domain Approach*,
   2nd ed., Wiley–IEEE Press, 2012, §2.3 (random-phase multisines as band-limited noise).
.. [3] NumPy documentation, "Parallel random number generation" (SeedSequence spawning),
   https://numpy.org/doc/stable/reference/random/parallel.html
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from fosmc.robot import RobotParams

__all__ = [
    "Disturbance",
    "Sinusoid",
    "Step",
    "BandLimitedNoise",
    "Decaying",
    "Sum",
    "NoDisturbance",
    "Mismatch",
    "SensorNoise",
    "PoseSensorNoise",
    "saturate",
]

_TWO_PI = 2.0 * np.pi
_HALF_PI = 0.5 * np.pi
# Largest number of elements a grid evaluation builds at once (bounds temporary memory).
_GRID_BLOCK_ELEMENTS = 1 << 22


# ---------------------------------------------------------------------- validation helpers
def _channels(name: str, value, *, width: int = 3, minimum: float | None = None,
              strict: bool = False) -> tuple[np.ndarray, int | None]:
    """A per-channel parameter as a (1, width) or (B, width) float array, and its batch size.

    A scalar or a (width,) array is shared (batch None); a (B, width) array has batch B.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr, batch = np.full((1, width), float(arr)), None
    elif arr.shape == (width,):
        arr, batch = arr[None, :], None
    elif arr.ndim == 2 and arr.shape[1] == width and arr.shape[0] >= 1:
        batch = arr.shape[0]
    else:
        raise ValueError(f"`{name}` must be a scalar, shape ({width},) or (B, {width}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {float(arr[~np.isfinite(arr)][0])!r}")
    if minimum is not None:
        bad = arr <= minimum if strict else arr < minimum
        if np.any(bad):
            rule = ">" if strict else ">="
            raise ValueError(f"`{name}` must be {rule} {minimum:g}, got {float(arr[bad][0])!r}")
    return np.ascontiguousarray(arr), batch


def _run_scalar(name: str, value, *, allow_inf: bool = False) -> tuple[float | np.ndarray, int | None]:
    """A scalar shared by all runs (float) or one value per run ((B,) array)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size == 0):
        raise ValueError(f"`{name}` must be a scalar or a (B,) array of runs, got shape {arr.shape}")
    ok = ~np.isnan(arr) if allow_inf else np.isfinite(arr)
    if not np.all(ok):
        raise ValueError(f"`{name}` must be {'a number' if allow_inf else 'finite'}, got {float(arr[~ok].flat[0])!r}")
    return (float(arr), None) if arr.ndim == 0 else (arr, arr.shape[0])


def _common_batch(**batches: int | None) -> int | None:
    """The batch size several named arguments agree on (None = shared); 1 does not broadcast here."""
    named = {k: b for k, b in batches.items() if b is not None}
    if len(set(named.values())) > 1:
        detail = ", ".join(f"`{k}` has {b}" for k, b in named.items())
        raise ValueError(f"per-run arguments must have the same number of runs: {detail}")
    return next(iter(named.values()), None)


def _seed_sources(seed, batch: int | None) -> tuple[list, int | None]:
    """Seeds for ``numpy.random.default_rng``, one per run, following the module's seed rule."""
    if isinstance(seed, np.random.SeedSequence):
        seed = [seed]
    if isinstance(seed, (numbers.Integral, np.integer)) and not isinstance(seed, bool):
        seed = int(seed)
        if seed < 0:
            raise ValueError(f"`seed` must be >= 0, got {seed!r}")
        if batch is None:
            return [seed], None
        return list(np.random.SeedSequence(seed).spawn(batch)), batch
    if isinstance(seed, (list, tuple)) and seed and all(isinstance(s, np.random.SeedSequence) for s in seed):
        sources = list(seed)
    else:
        arr = np.asarray(seed)
        if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"`seed` must be an int or a 1-D array of ints (one per run), got {seed!r}")
        if np.any(arr < 0):
            raise ValueError(f"`seed` must be >= 0, got {int(arr[arr < 0][0])!r}")
        sources = [int(s) for s in arr]
    if batch is not None and len(sources) != batch:
        raise ValueError(f"`seed` must hold one seed per run ({batch}), got {len(sources)}")
    return sources, len(sources)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _time_grid(t) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"`t` must be a 1-D array of times, got shape {arr.shape}")
    return arr


def _shared_or_runs(arr: np.ndarray, batch: int | None) -> np.ndarray:
    """A stored (1, k) / (B, k) parameter as the user sees it: (k,) when shared."""
    return arr[0].copy() if batch is None else arr.copy()


# ---------------------------------------------------------------------- the protocol
class Disturbance(ABC):
    """An external disturbance τ_d(t) = [d₁, d₂, d₃] in q-coordinates (N, N, N·m), as in (2.1).

    Subclasses implement ``__call__`` (cheap: it runs 4 times per step of a 1 kHz loop) and
    :meth:`sample_grid` (vectorised). Disturbances add: ``a + b`` is a :class:`Sum`, and
    ``sum([...])`` works.
    """

    #: True when the disturbance is identically zero (the simulator may then skip it).
    is_zero: bool = False
    _batch: int | None = None

    @abstractmethod
    def __call__(self, t: float) -> np.ndarray:
        """τ_d at time ``t`` in s: a (1, 3) array when shared by all runs, else (B, 3). Do not modify it."""

    @abstractmethod
    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        """τ_d on a time grid, shape ``(n_t, 1, 3)`` (shared) or ``(n_t, B, 3)``; ``[i]`` equals ``self(t[i])``."""

    @property
    def batch_size(self) -> int | None:
        """Number of runs the parameters describe; None when every run sees the same τ_d."""
        return self._batch

    def __add__(self, other):
        if not isinstance(other, Disturbance):
            return NotImplemented
        return Sum([self, other])

    def __radd__(self, other):
        if isinstance(other, numbers.Number) and other == 0:  # sum([...]) starts from 0
            return self
        return NotImplemented


class NoDisturbance(Disturbance):
    """τ_d = 0. Calls return one read-only (1, 3) zero array; :attr:`is_zero` is True."""

    is_zero = True

    def __init__(self) -> None:
        self._zero = _readonly(np.zeros((1, 3)))

    def __call__(self, t: float) -> np.ndarray:
        return self._zero

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        return np.zeros((_time_grid(t).shape[0], 1, 3))

    def __repr__(self) -> str:
        return "NoDisturbance()"


class Sinusoid(Disturbance):
    """A sinusoidal disturbance, τ_d,i(t) = a_i sin(2π f_i t + φ_i) per channel.

    Parameters
    ----------
    amplitude : scalar, (3,) or (B, 3) array
        a in N, N, N·m (any sign).
    frequency : scalar, (3,) or (B, 3) array
        f in Hz, >= 0.
    phase : scalar, (3,) or (B, 3) array
        φ in rad.
    """

    def __init__(self, amplitude, frequency, phase=0.0) -> None:
        a, ba = _channels("amplitude", amplitude)
        f, bf = _channels("frequency", frequency, minimum=0.0)
        p, bp = _channels("phase", phase)
        self._batch = _common_batch(amplitude=ba, frequency=bf, phase=bp)
        self.amplitude = _shared_or_runs(a, ba)
        self.frequency = _shared_or_runs(f, bf)
        self.phase = _shared_or_runs(p, bp)
        self._a, self._omega, self._phase = a, _TWO_PI * f, p

    def __call__(self, t: float) -> np.ndarray:
        return np.sin(self._omega * t + self._phase) * self._a

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        t = _time_grid(t)[:, None, None]
        return np.sin(t * self._omega + self._phase) * self._a

    def kernel_parameters(self) -> dict[str, np.ndarray]:
        """a, ω = 2π f and φ, (3,) or (B, 3) each: what :func:`fosmc.kernels.disturbance.pack` packs."""
        return {"amplitude": self._a, "omega": self._omega, "phase": self._phase}

    def __repr__(self) -> str:
        return f"Sinusoid(amplitude={self.amplitude.tolist()}, frequency={self.frequency.tolist()}, phase={self.phase.tolist()})"


class Step(Disturbance):
    """A constant disturbance switched on over [start, stop): τ_d = a there, 0 elsewhere.

    Parameters
    ----------
    amplitude : scalar, (3,) or (B, 3) array
        a in N, N, N·m.
    start : float or (B,) array
        Switch-on time in s.
    stop : float or (B,) array, optional
        Switch-off time in s, > start; default never (``inf``).
    """

    def __init__(self, amplitude, start: float = 0.0, stop: float | None = None) -> None:
        a, ba = _channels("amplitude", amplitude)
        start_v, bs = _run_scalar("start", start)
        stop_v, be = _run_scalar("stop", math.inf if stop is None else stop, allow_inf=True)
        if np.any(np.asarray(stop_v) <= np.asarray(start_v)):
            raise ValueError(f"`stop` must be > `start`, got stop={stop_v!r}, start={start_v!r}")
        self._batch = _common_batch(amplitude=ba, start=bs, stop=be)
        self.amplitude = _shared_or_runs(a, ba)
        self.start, self.stop = start_v, stop_v
        self._per_run_times = bs is not None or be is not None
        if self._per_run_times:
            self._start_col = np.broadcast_to(np.asarray(start_v, dtype=float), (self._batch,))[:, None].copy()
            self._stop_col = np.broadcast_to(np.asarray(stop_v, dtype=float), (self._batch,))[:, None].copy()
            self._a = a
        else:
            self._a = _readonly(a.copy())
            self._zero = _readonly(np.zeros_like(a))

    def __call__(self, t: float) -> np.ndarray:
        if self._per_run_times:
            return self._a * ((self._start_col <= t) & (t < self._stop_col))
        return self._a if self.start <= t < self.stop else self._zero

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        t = _time_grid(t)[:, None, None]
        if self._per_run_times:
            return self._a * ((self._start_col <= t) & (t < self._stop_col))
        return self._a * ((self.start <= t) & (t < self.stop))

    def kernel_parameters(self) -> dict[str, np.ndarray]:
        """a (3,) or (B, 3), and the switch-on/off times, scalars or (B, 1) columns."""
        if self._per_run_times:
            return {"amplitude": self._a, "start": self._start_col, "stop": self._stop_col}
        return {"amplitude": self._a, "start": np.asarray(self.start, dtype=float),
                "stop": np.asarray(self.stop, dtype=float)}

    def __repr__(self) -> str:
        return f"Step(amplitude={self.amplitude.tolist()}, start={self.start!r}, stop={self.stop!r})"


class Decaying(Disturbance):
    """A decaying disturbance τ_d,i(t) = a_i e^(−λ_i t) sin(2π f_i t + φ_i), square-integrable on [0, ∞).

    The default phase π/2 makes ``Decaying(a, rate)`` the plain exponential a e^(−λ t)
    (frequency 0) and ``Decaying(a, rate, f)`` a decaying cosine; pass ``phase=0`` for a
    decaying sine. The sine convention is the one :class:`Sinusoid` uses, so a sinusoid and
    its decaying version share their parameters.

    Being in L²[0, ∞), this is the kind of disturbance the paper's Property 2 asks for
    (‖τ̄_d‖ ≤ g₃ with g₃ ∈ L²); :meth:`l2_norm_squared` gives its energy exactly.

    Parameters
    ----------
    amplitude : scalar, (3,) or (B, 3) array
        a in N, N, N·m.
    rate : scalar, (3,) or (B, 3) array
        Decay rate λ in 1/s, > 0.
    frequency : scalar, (3,) or (B, 3) array
        f in Hz, >= 0.
    phase : scalar, (3,) or (B, 3) array
        φ in rad.

    References
    ----------
    .. [1] Kumar & Chaudhary 2025, Property 2.
    """

    def __init__(self, amplitude, rate, frequency=0.0, phase=_HALF_PI) -> None:
        a, ba = _channels("amplitude", amplitude)
        lam, bl = _channels("rate", rate, minimum=0.0, strict=True)
        f, bf = _channels("frequency", frequency, minimum=0.0)
        p, bp = _channels("phase", phase)
        self._batch = _common_batch(amplitude=ba, rate=bl, frequency=bf, phase=bp)
        self.amplitude, self.rate = _shared_or_runs(a, ba), _shared_or_runs(lam, bl)
        self.frequency, self.phase = _shared_or_runs(f, bf), _shared_or_runs(p, bp)
        self._a, self._lam, self._omega, self._phase = a, lam, _TWO_PI * f, p
        self._neg_rate = -lam
        self._oscillates = bool(np.any(f != 0.0))
        self._a_sin_phase = a * np.sin(p)  # the whole signal's factor when f = 0

    def __call__(self, t: float) -> np.ndarray:
        if self._oscillates:
            return np.exp(self._neg_rate * t) * np.sin(self._omega * t + self._phase) * self._a
        return np.exp(self._neg_rate * t) * self._a_sin_phase

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        t = _time_grid(t)[:, None, None]
        return np.exp(t * self._neg_rate) * np.sin(t * self._omega + self._phase) * self._a

    def l2_norm_squared(self, t_final: float = math.inf) -> np.ndarray:
        """∫₀^T τ_d,i(t)² dt per channel, in closed form (default T = ∞).

        With ω = 2πf and z = 2(iω − λ),

            ∫₀^T a² e^(−2λt) sin²(ωt + φ) dt = (a²/2) [ (1 − e^(−2λT)) / (2λ) − Re(e^(2iφ) (e^(zT) − 1) / z) ],

        which for T = ∞ is (a²/2) [1/(2λ) − (λ cos 2φ − ω sin 2φ) / (2(λ² + ω²))].

        Parameters
        ----------
        t_final : float
            Upper limit T in s, >= 0 (``inf`` allowed).

        Returns
        -------
        (3,) or (B, 3) array
            In N²·s, N²·s and N²·m²·s.
        """
        t_final = float(t_final)
        if not t_final >= 0:
            raise ValueError(f"`t_final` must be >= 0, got {t_final!r}")
        lam, omega, phase, a = np.broadcast_arrays(self._lam, self._omega, self._phase, self._a)
        z = 2.0 * (1j * omega - lam)
        if math.isinf(t_final):
            decay, growth = 1.0, -1.0 + 0j
        else:
            decay, growth = -np.expm1(-2.0 * lam * t_final), np.expm1(z * t_final)
        value = 0.5 * a**2 * (decay / (2.0 * lam) - (np.exp(2j * phase) * growth / z).real)
        return value[0] if self._batch is None else value

    def kernel_parameters(self) -> dict[str, np.ndarray]:
        """a, −λ, ω = 2π f and φ, (3,) or (B, 3) each."""
        return {"amplitude": self._a, "neg_rate": self._neg_rate, "omega": self._omega, "phase": self._phase}

    def __repr__(self) -> str:
        return (f"Decaying(amplitude={self.amplitude.tolist()}, rate={self.rate.tolist()}, "
                f"frequency={self.frequency.tolist()}, phase={self.phase.tolist()})")


class BandLimitedNoise(Disturbance):
    """Seeded band-limited random disturbance, evaluable at any t: a random-phase multisine.

    Each channel of each run is ::

        τ_d,i(t) = σ_i √(2/K) Σ_{k=1..K} sin(2π f_k t + φ_{i,k}),

    with K = ``components`` frequencies f_k in (0, cutoff], one in each of the K equal bands
    ((k−1)/K·cutoff, k/K·cutoff] at a random place (stratified, so the spectrum is flat up to
    the cutoff and nothing lies above it), and phases φ uniform on [0, 2π) drawn from the
    run's own generator (see the module's seed rule). The long-run mean square is exactly σ²
    (equal amplitudes √(2/K) σ); for large K the values are close to Gaussian [2]_. Being a
    finite sum of sines, the signal is a smooth deterministic function of t, as evaluating it
    at the RK4 stages requires.

    The frequencies are shared by all runs and channels (they come from ``frequency_seed``;
    the runs differ by their phases). This keeps a call at 2K sines plus one (3B × 2K)
    matrix–vector product, instead of 3BK sines: about 12 times faster at B = 1000. The
    product is done row by row in a fixed order, so a run's values are the same bit for bit
    whatever batch it is in, and :meth:`sample_grid` gives the same bits as calls.

    Parameters
    ----------
    std : scalar, (3,) or (B, 3) array
        RMS σ per channel in N, N, N·m, >= 0.
    cutoff : float
        Highest frequency in Hz, > 0.
    seed : int, (B,) array of ints, or sequence of numpy.random.SeedSequence
        Phases' seed(s); see the module docstring.
    components : int
        Number K of sinusoids, >= 1.
    frequency_seed : int
        Seed of the shared frequency set.

    References
    ----------
    .. [2] Pintelon & Schoukens 2012, §2.3 (random-phase multisines).
    """

    def __init__(self, std, cutoff: float, seed, components: int = 32, frequency_seed: int = 0) -> None:
        s, bs = _channels("std", std, minimum=0.0)
        cutoff = float(cutoff)
        if not (math.isfinite(cutoff) and cutoff > 0):
            raise ValueError(f"`cutoff` must be a finite frequency > 0 Hz, got {cutoff!r}")
        if not isinstance(components, (numbers.Integral, np.integer)) or components < 1:
            raise ValueError(f"`components` must be an int >= 1, got {components!r}")
        if not isinstance(frequency_seed, (numbers.Integral, np.integer)) or frequency_seed < 0:
            raise ValueError(f"`frequency_seed` must be an int >= 0, got {frequency_seed!r}")
        K = int(components)
        sources, bseed = _seed_sources(seed, bs)
        self._batch = _common_batch(std=bs, seed=bseed)
        self.std, self.cutoff, self.components = _shared_or_runs(s, bs), cutoff, K
        u = np.random.default_rng(int(frequency_seed)).random(K)  # [0, 1)
        self.frequencies = _readonly(cutoff * (np.arange(1, K + 1) - u) / K)  # in (0, cutoff]
        phases = np.stack([np.random.default_rng(src).uniform(0.0, _TWO_PI, size=(3, K)) for src in sources])
        self.phases = _readonly(phases)  # (1 or B, 3, K)
        scale = (s * math.sqrt(2.0 / K))[:, :, None]  # (1 or B, 3, 1)
        # a sin(ωt + φ) = a cos φ · sin ωt + a sin φ · cos ωt
        coef = np.concatenate(np.broadcast_arrays(scale * np.cos(phases), scale * np.sin(phases)), axis=-1)
        self._shape = coef.shape[:2]
        self._coef = np.ascontiguousarray(coef.reshape(-1, 2 * K))  # (3·runs, 2K)
        omega = _TWO_PI * self.frequencies
        self._omega2 = np.concatenate([omega, omega])
        self._phase2 = np.concatenate([np.zeros(K), np.full(K, _HALF_PI)])

    def __call__(self, t: float) -> np.ndarray:
        # einsum, not np.dot: BLAS rounds a row's dot product differently depending on how many
        # rows it is given, and a run must see the same τ_d bit for bit in any batch.
        return np.einsum("rk,k->r", self._coef, np.sin(self._omega2 * t + self._phase2)).reshape(self._shape)

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        t = _time_grid(t)
        out = np.empty((t.shape[0],) + self._shape)
        block = max(1, _GRID_BLOCK_ELEMENTS // max(self._omega2.size, self._coef.shape[0]))
        for i in range(0, t.shape[0], block):
            trig = np.sin(np.multiply.outer(t[i:i + block], self._omega2) + self._phase2)
            # einsum as in __call__: each (time, run) value is rounded the same way as a call,
            # whatever the number of times or runs (BLAS would not promise that).
            out[i:i + block] = np.einsum("tk,rk->tr", trig, self._coef).reshape((-1,) + self._shape)
        return out

    @property
    def mean_square(self) -> np.ndarray:
        """The exact long-run mean square per channel, Σ_k (σ√(2/K))²/2 = σ²; (3,) or (B, 3)."""
        return self.std**2

    def kernel_parameters(self) -> dict[str, np.ndarray]:
        """The sum as Σ_k c_k sin(ω_k t + φ_k) over 2K sines shared by the channels: ``coef``
        (runs, 3, 2K), ``omega`` and ``phase`` (2K,)."""
        return {"coef": self._coef.reshape(self._shape + (self._omega2.size,)), "omega": self._omega2,
                "phase": self._phase2}

    def __repr__(self) -> str:
        return (f"BandLimitedNoise(std={self.std.tolist()}, cutoff={self.cutoff!r}, "
                f"components={self.components}, batch_size={self._batch})")


class Sum(Disturbance):
    """The sum of disturbance terms. Nested sums are flattened and zero terms dropped.

    Parameters
    ----------
    terms : iterable of Disturbance
        Their batch sizes must agree, except that shared terms (None) and single-run terms
        (1) broadcast against any batch.
    """

    def __init__(self, terms: Iterable[Disturbance]) -> None:
        flat: list[Disturbance] = []
        for term in terms:
            if not isinstance(term, Disturbance):
                raise ValueError(f"`terms` must hold Disturbance objects, got {term!r}")
            flat.extend(term.terms if isinstance(term, Sum) else [term])
        self.terms = tuple(term for term in flat if not term.is_zero)
        sizes = {term.batch_size for term in self.terms} - {None}
        if len(sizes - {1}) > 1:
            raise ValueError(
                f"disturbance terms have batch sizes {sorted(sizes)}; they must agree (1 and shared terms broadcast)"
            )
        self._batch = max(sizes) if sizes else None
        self.is_zero = not self.terms
        self._zero = _readonly(np.zeros((1, 3)))
        self._first, self._rest = (self.terms[0], self.terms[1:]) if self.terms else (None, ())

    def __call__(self, t: float) -> np.ndarray:
        if self._first is None:
            return self._zero
        out = self._first(t)
        for term in self._rest:
            out = out + term(t)
        return out

    def sample_grid(self, t: np.ndarray) -> np.ndarray:
        t = _time_grid(t)
        if not self.terms:
            return np.zeros((t.shape[0], 1, 3))
        out = self.terms[0].sample_grid(t)
        for term in self.terms[1:]:
            out = out + term.sample_grid(t)
        return out

    def __repr__(self) -> str:
        return " + ".join(map(repr, self.terms)) if self.terms else "Sum([])"


# ---------------------------------------------------------------------- model mismatch
@dataclass(frozen=True)
class Mismatch:
    """Relative errors of the true plant against the nominal model the controller knows.

    ``true = nominal · (1 + δ)`` field by field; δ = 0.3 on ``mass`` is a robot 30 % heavier
    than the controller believes.

    Parameters
    ----------
    mass, inertia, wheel_radius : float or (B,) array
        Relative errors δ, each > −1 (the true value stays positive).
    """

    mass: float | np.ndarray = 0.0
    inertia: float | np.ndarray = 0.0
    wheel_radius: float | np.ndarray = 0.0

    def __post_init__(self) -> None:
        sizes = {}
        for field in dataclasses.fields(self):
            value, batch = _run_scalar(field.name, getattr(self, field.name))
            if np.any(np.asarray(value) <= -1.0):
                shown = value if batch is None else float(value[value <= -1.0][0])
                raise ValueError(f"`{field.name}` must be > -1 (a relative error), got {shown!r}")
            if batch is not None:
                value = _readonly(value.copy())
                sizes[field.name] = batch
            object.__setattr__(self, field.name, value)
        _common_batch(**sizes)

    @property
    def batch_size(self) -> int | None:
        """Number of runs described by array fields, or None when all are scalars."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray):
                return value.shape[0]
        return None

    def apply(self, nominal: RobotParams) -> RobotParams:
        """The true robot: ``nominal`` with mass, inertia and wheel radius scaled by (1 + δ).

        Parameters
        ----------
        nominal : fosmc.robot.RobotParams
            The model the controller is designed on (scalars or (B,) arrays).

        Returns
        -------
        fosmc.robot.RobotParams
            The plant's parameters; fields with δ = 0 are passed through unchanged.
        """
        mine, theirs = self.batch_size, nominal.batch_size
        if mine is not None and theirs is not None and mine != theirs:
            raise ValueError(f"`nominal` has {theirs} runs but the mismatch has {mine}")
        changes = {}
        for field in dataclasses.fields(self):
            delta = getattr(self, field.name)
            if np.any(np.asarray(delta) != 0.0):
                changes[field.name] = np.asarray(getattr(nominal, field.name)) * (1.0 + np.asarray(delta))
                if changes[field.name].ndim == 0:
                    changes[field.name] = float(changes[field.name])
        return nominal.replace(**changes) if changes else nominal


# ---------------------------------------------------------------------- sensor noise
class SensorNoise:
    """Additive Gaussian noise on the measured χ = [y, Θ] and χ̇ = [ẏ, Θ̇], one draw per control step.

    Each run has its own generator (see the module's seed rule) and draws, at every step, four
    standard normals [z_y, z_Θ, z_ẏ, z_Θ̇] in that order, scaled by the standard deviations.
    The draws are made ``chunk`` steps at a time, so a step costs O(1) numpy calls, and
    because the generators are consumed in order the sequence a run sees depends neither on
    ``chunk`` nor on the batch it is in, nor on the other channel's standard deviation.
    When every standard deviation is 0 nothing is drawn and :meth:`next` returns zeros.

    Parameters
    ----------
    std_chi : scalar, (2,) or (B, 2) array
        Standard deviations of the noise on [y, Θ], in m and rad, >= 0.
    std_chi_dot : scalar, (2,) or (B, 2) array
        Standard deviations of the noise on [ẏ, Θ̇], in m/s and rad/s, >= 0.
    seed : int, (B,) array of ints, or sequence of numpy.random.SeedSequence
        See the module docstring. With no batch (shared stds, int seed, no ``batch_size``)
        one stream is drawn and broadcast: every run sees the same noise.
    chunk : int
        Steps drawn at a time, >= 1.
    batch_size : int, optional
        Number of runs, when neither the stds nor the seed say it.
    """

    def __init__(self, std_chi=0.0, std_chi_dot=0.0, seed=0, chunk: int = 1024,
                 batch_size: int | None = None) -> None:
        sc, bc = _channels("std_chi", std_chi, width=2, minimum=0.0)
        sd, bd = _channels("std_chi_dot", std_chi_dot, width=2, minimum=0.0)
        if batch_size is not None and (not isinstance(batch_size, (numbers.Integral, np.integer)) or batch_size < 1):
            raise ValueError(f"`batch_size` must be an int >= 1, got {batch_size!r}")
        if not isinstance(chunk, (numbers.Integral, np.integer)) or chunk < 1:
            raise ValueError(f"`chunk` must be an int >= 1, got {chunk!r}")
        batch = _common_batch(std_chi=bc, std_chi_dot=bd, batch_size=batch_size)
        self._sources, batch = _seed_sources(seed, batch)
        self._batch = batch
        runs = 1 if batch is None else batch
        self.chunk = int(chunk)
        self.std_chi, self.std_chi_dot = _shared_or_runs(sc, bc), _shared_or_runs(sd, bd)
        self._std = np.ascontiguousarray(np.broadcast_to(np.concatenate(np.broadcast_arrays(sc, sd), axis=1), (runs, 4)))
        self._split = 2  # next() returns the first 2 channels and the rest
        self.is_zero = not np.any(self._std)
        self._zeros = (_readonly(np.zeros((runs, 2))), _readonly(np.zeros((runs, 2))))
        self.reset()

    @property
    def batch_size(self) -> int | None:
        """Number of runs with their own stream, or None for one stream shared by all runs."""
        return self._batch

    def reset(self) -> None:
        """Restart every run's stream from its seed."""
        self._generators = [] if self.is_zero else [np.random.default_rng(src) for src in self._sources]
        self._buf = None
        self._i = self.chunk

    def _refill(self) -> None:
        width = self._std.shape[1]
        buf = np.empty((self.chunk, self._std.shape[0], width))
        for r, gen in enumerate(self._generators):
            buf[:, r, :] = gen.standard_normal((self.chunk, width))
        buf *= self._std
        self._buf = _readonly(buf)
        self._i = 0

    def next(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise of one control step.

        Returns
        -------
        noise_chi : (B, 2) array, or (1, 2) when shared
            To add to the measured [y, Θ].
        noise_chi_dot : (B, 2) array, or (1, 2) when shared
            To add to the measured [ẏ, Θ̇]. Both are read-only views.
        """
        if self.is_zero:
            return self._zeros
        if self._i == self.chunk:
            self._refill()
        z = self._buf[self._i]
        self._i += 1
        return z[:, :self._split], z[:, self._split:]

    __next__ = next

    def __iter__(self) -> "SensorNoise":
        return self

    def sample_grid(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The first ``n_steps`` draws after a reset, without touching the live streams.

        Returns
        -------
        noise_chi, noise_chi_dot : (n_steps, B, 2) arrays (B = 1 when shared)
            Step i equals the i-th :meth:`next` after :meth:`reset`.
        """
        if not isinstance(n_steps, (numbers.Integral, np.integer)) or n_steps < 0:
            raise ValueError(f"`n_steps` must be an int >= 0, got {n_steps!r}")
        width = self._std.shape[1]
        z = np.zeros((int(n_steps), self._std.shape[0], width))
        if not self.is_zero:
            for r, src in enumerate(self._sources):
                z[:, r, :] = np.random.default_rng(src).standard_normal((int(n_steps), width))
            z *= self._std
        return z[:, :, :self._split], z[:, :, self._split:]

    @classmethod
    def zero(cls, batch_size: int | None = None) -> "SensorNoise":
        """No sensor noise: :meth:`next` returns zeros and costs nothing."""
        return cls(0.0, 0.0, seed=0, batch_size=batch_size)

    def __repr__(self) -> str:
        return (f"SensorNoise(std_chi={self.std_chi.tolist()}, std_chi_dot={self.std_chi_dot.tolist()}, "
                f"chunk={self.chunk}, batch_size={self._batch})")


class PoseSensorNoise(SensorNoise):
    """Additive Gaussian noise on a pose measurement: [x, y, Θ] and ν = [v, ω], one draw per control step.

    As :class:`SensorNoise` (its generators, chunks and seed rule), with five standard normals
    [z_x, z_y, z_Θ, z_v, z_ω] per step and run, scaled by the standard deviations;
    :meth:`next` returns the noise on the pose (B, 3) and on ν (B, 2).

    Parameters
    ----------
    std_pose : scalar, (3,) or (B, 3) array
        Standard deviations on [x, y, Θ], in m, m and rad, >= 0.
    std_nu : scalar, (2,) or (B, 2) array
        Standard deviations on [v, ω], in m/s and rad/s, >= 0.
    seed, chunk, batch_size
        As for :class:`SensorNoise`.
    """

    def __init__(self, std_pose=0.0, std_nu=0.0, seed=0, chunk: int = 1024, batch_size: int | None = None) -> None:
        sp, bp = _channels("std_pose", std_pose, width=3, minimum=0.0)
        sn, bn = _channels("std_nu", std_nu, width=2, minimum=0.0)
        super().__init__(0.0, 0.0, seed=seed, chunk=chunk, batch_size=_common_batch(std_pose=bp, std_nu=bn,
                                                                                     batch_size=batch_size))
        runs = self._std.shape[0]
        self.std_pose, self.std_nu = _shared_or_runs(sp, bp), _shared_or_runs(sn, bn)
        self._std = np.ascontiguousarray(np.concatenate([np.broadcast_to(sp, (runs, 3)), np.broadcast_to(sn, (runs, 2))],
                                                        axis=1))
        self._split = 3
        self.is_zero = not np.any(self._std)
        self._zeros = (_readonly(np.zeros((runs, 3))), _readonly(np.zeros((runs, 2))))
        self.reset()

    def __repr__(self) -> str:
        return (f"PoseSensorNoise(std_pose={self.std_pose.tolist()}, std_nu={self.std_nu.tolist()}, "
                f"chunk={self.chunk}, batch_size={self._batch})")


# ---------------------------------------------------------------------- actuator limit
def saturate(tau: np.ndarray, limit: float | np.ndarray) -> np.ndarray:
    """Clip wheel torques to a symmetric actuator limit, |τ_i| <= limit.

    Parameters
    ----------
    tau : (B, 2) array
        Commanded torques [τ_R, τ_L] in N·m.
    limit : float, (B,) or (B, 1) array
        Limit in N·m per run, > 0; ``inf`` means no limit.

    Returns
    -------
    (B, 2) array
        The torques the motors deliver. With a scalar infinite limit, ``tau`` itself is
        returned (no copy); otherwise a new array.
    """
    if isinstance(limit, (float, int)) and not isinstance(limit, bool):
        if not limit > 0:
            raise ValueError(f"`limit` must be > 0 (inf for none), got {limit!r}")
        if limit == math.inf:
            return tau
        return np.minimum(np.maximum(tau, -limit), limit)
    lim = np.asarray(limit, dtype=float)
    if lim.ndim == 2 and lim.shape[1] == 1:  # a (B, 1) column, as problems store it
        lim = lim[:, 0]
    if lim.ndim > 1:
        raise ValueError(f"`limit` must be a scalar, a (B,) or a (B, 1) array of runs, got shape {lim.shape}")
    if not np.all(lim > 0):  # also rejects NaN
        bad = lim[~(lim > 0)] if lim.ndim else lim
        raise ValueError(f"`limit` must be > 0 (inf for none), got {float(np.ravel(bad)[0])!r}")
    if lim.ndim == 1:
        if lim.shape[0] != np.shape(tau)[0]:
            raise ValueError(f"`limit` must have one entry per run ({np.shape(tau)[0]}), got {lim.shape[0]}")
        lim = lim[:, None]
    return np.minimum(np.maximum(tau, -lim), lim)
