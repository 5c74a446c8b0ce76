"""Figures of merit of simulated runs, each computed from a :class:`fosmc.result.Result` only.

Every function takes a Result whose series are shaped ``(n_t, B, ...)`` (time first, then
runs; trailing component axes are flattened to k channels) and returns one value per run:
``(B,)`` or ``(B, k)``. Conventions shared by all of them:

* **Integrals** use the trapezoidal rule on the recorded grid ``result.t`` (the uniform
  control grid); its error is O(h²) for smooth signals.
* **Windows.** ``t_start``/``t_end`` (s, absolute times on ``result.t``) keep the samples with
  t_start ≤ t ≤ t_end (to a tolerance of 10⁻⁹ h); the integration interval is then from the
  first to the last kept sample, and (5.1) divides by its length.
* **One pass.** Every time reduction (integrals, total variation, maxima, the samples the
  settling and reaching times are located from) comes from one compiled walk over the series
  (:func:`fosmc.kernels.metrics.channel_stats`), in time order with the arithmetic of the
  trapezoid rule written out, so a run's values do not depend on its batch or on the memory
  layout of the series.
* **Failed runs** (``result.success[b]`` False) get NaN in every metric, whatever their
  series hold: a run stopped early (e.g. near the chart singularity) holds NaN after the stop,
  and a partial horizon must not be compared with full ones. NaN inside a successful run
  propagates as NaN.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, eq. (5.1) and Table 1.
.. [2] K. J. Åström, R. M. Murray, "Feedback Systems", 2nd ed., Princeton University Press,
   2021, Section 5.3 (settling time, integral error criteria).
.. [3] V. Utkin, J. Guldner, J. Shi, "Sliding Mode Control in Electro-Mechanical Systems",
   2nd ed., CRC Press, 2009, Chapter 8 (chattering; reaching phase).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fosmc.result import Result

__all__ = [
    "MetricInfo",
    "METRICS",
    "DEFAULT_BAND",
    "DEFAULT_SETTLE",
    "l2_norm",
    "ise",
    "iae",
    "max_abs",
    "settling_time",
    "reaching_time",
    "control_energy",
    "chattering",
    "peak_torque",
    "summary",
    "POSE_METRICS",
    "DEFAULT_POSE_SETTLE",
    "pose_summary",
]

#: Default settling window of :func:`summary`, s (capped at half the horizon).
DEFAULT_SETTLE = 2.0

#: Default settling band of :func:`summary` per error channel: 0.01 m on y, 0.01 rad on Θ.
DEFAULT_BAND = (0.01, 0.01)

#: Default transient of :func:`pose_summary`, s (capped at half the horizon): a path tracker
#: starts off its path (a pose error of decimetres) and its kinematic loop converges at
#: rates of about 1/s, so after 5 s the initial error has decayed by e⁻⁵ < 1 %.
DEFAULT_POSE_SETTLE = 5.0


@dataclass(frozen=True)
class MetricInfo:
    """What a :func:`summary` key means, for tables and reports.

    Attributes
    ----------
    unit : str
        SI unit of the value.
    description : str
        One line.
    label : str
        Short header for a table (the paper's notation where it has one).
    lower_is_better : bool
        True for every metric here (errors, times, energies, variation).
    """

    unit: str
    description: str
    label: str
    lower_is_better: bool = True


#: The keys :func:`summary` returns for the standard series (error channels y, Θ;
#: wheels right, left). ``reaching_time_*`` appears only when a threshold is given.
METRICS: dict[str, MetricInfo] = {
    "l2_y": MetricInfo("m", "RMS tracking error of y over the horizon, eq. (5.1) per channel", "L²[χ̄₁]"),
    "l2_theta": MetricInfo("rad", "RMS tracking error of Θ over the horizon, eq. (5.1) per channel", "L²[χ̄₂]"),
    "ise_y": MetricInfo("m²·s", "integral of the squared error of y", "ISE[χ̄₁]"),
    "ise_theta": MetricInfo("rad²·s", "integral of the squared error of Θ", "ISE[χ̄₂]"),
    "iae_y": MetricInfo("m·s", "integral of the absolute error of y", "IAE[χ̄₁]"),
    "iae_theta": MetricInfo("rad·s", "integral of the absolute error of Θ", "IAE[χ̄₂]"),
    "max_after_settle_y": MetricInfo("m", "largest |error of y| after the settling window", "max|χ̄₁|, t ≥ t_s"),
    "max_after_settle_theta": MetricInfo("rad", "largest |error of Θ| after the settling window", "max|χ̄₂|, t ≥ t_s"),
    "settling_time_y": MetricInfo("s", "time after which |error of y| stays inside its band (inf: never)", "T_s[χ̄₁]"),
    "settling_time_theta": MetricInfo("s", "time after which |error of Θ| stays inside its band (inf: never)", "T_s[χ̄₂]"),
    "control_energy": MetricInfo("N²·m²·s", "integral of the squared wheel torques, ∫‖τ‖² dt", "∫‖τ‖²"),
    "chattering_right": MetricInfo("N·m", "total variation of the right-wheel torque (grid-dependent)", "TV[τ_R]"),
    "chattering_left": MetricInfo("N·m", "total variation of the left-wheel torque (grid-dependent)", "TV[τ_L]"),
    "peak_torque": MetricInfo("N·m", "largest |wheel torque| over both wheels and the horizon", "max|τ|"),
    "reaching_time_y": MetricInfo("s", "first time |r| of the y channel falls below the threshold (inf: never)", "T_r[r₁]"),
    "reaching_time_theta": MetricInfo("s", "first time |r| of the Θ channel falls below the threshold (inf: never)", "T_r[r₂]"),
}


#: The keys :func:`pose_summary` returns (a full-pose run: pose error channels x, y, θ in the
#: robot frame; the position error; the cross-track error). ``peak_grip`` appears when the
#: result holds ``traction`` (MuJoCo) or ``grip_used`` (the model's friction-circle share).
POSE_METRICS: dict[str, MetricInfo] = {
    "l2_x": MetricInfo("m", "RMS of e_x (the reference ahead of the robot) over the horizon", "L²[e_x]"),
    "l2_y": MetricInfo("m", "RMS of e_y (the reference to the robot's left) over the horizon", "L²[e_y]"),
    "l2_theta": MetricInfo("rad", "RMS of the heading error e_θ over the horizon", "L²[e_θ]"),
    "rms_position": MetricInfo("m", "RMS of the position error ‖p_d − p‖ after the transient", "RMS‖e_p‖, t ≥ t_s"),
    "max_position": MetricInfo("m", "largest position error after the transient", "max‖e_p‖, t ≥ t_s"),
    "rms_heading": MetricInfo("rad", "RMS of the heading error after the transient", "RMS|e_θ|, t ≥ t_s"),
    "rms_cross_track": MetricInfo("m", "RMS of the cross-track error after the transient", "RMS|e_⊥|, t ≥ t_s"),
    "max_cross_track": MetricInfo("m", "largest |cross-track error| after the transient", "max|e_⊥|, t ≥ t_s"),
    "control_energy": METRICS["control_energy"],
    "chattering_right": METRICS["chattering_right"],
    "chattering_left": METRICS["chattering_left"],
    "peak_torque": METRICS["peak_torque"],
    "peak_grip": MetricInfo("1", "largest share of the tyre friction μN a wheel used", "max grip"),
}


# ---------------------------------------------------------------------- helpers
def _channels(result: Result, name: str) -> np.ndarray:
    """Series ``name`` as a float array (n_t, B, k), trailing axes flattened."""
    values = np.asarray(result[name], dtype=float)
    return values.reshape(values.shape[0], values.shape[1], -1)


def _fail_nan(values: np.ndarray, result: Result) -> np.ndarray:
    values = np.array(values, dtype=float)
    values[~result.success] = np.nan
    return values


def _tolerance(t: np.ndarray) -> float:
    span = float(t[-1] - t[0]) if t.shape[0] > 1 else 1.0
    step = span / max(t.shape[0] - 1, 1)
    return 1e-9 * (step if step > 0 else 1.0)


def _check_time(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a number of seconds, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return x


def _window(result: Result, t_start, t_end) -> tuple[int, int]:
    """Indices [i0, i1) of the samples with t_start ≤ t ≤ t_end (at least two)."""
    t = result.t
    if t.shape[0] < 2:
        raise ValueError(f"the result must hold at least 2 samples to integrate, got {t.shape[0]}")
    lo = float(t[0]) if t_start is None else _check_time("t_start", t_start)
    hi = float(t[-1]) if t_end is None else _check_time("t_end", t_end)
    if lo >= hi:
        raise ValueError(f"`t_start` must be < `t_end`, got {lo!r} >= {hi!r}")
    tol = _tolerance(t)
    i0 = int(np.searchsorted(t, lo - tol, side="left"))
    i1 = int(np.searchsorted(t, hi + tol, side="right"))
    if i1 - i0 < 2:
        raise ValueError(
            f"the window [t_start, t_end] = [{lo!r}, {hi!r}] holds {max(i1 - i0, 0)} sample(s) of the grid "
            f"[{float(t[0])!r}, {float(t[-1])!r}]; at least 2 are needed"
        )
    return i0, i1


def _thresholds(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """A positive per-channel level broadcast to (B, k)."""
    arr = np.asarray(value, dtype=float)
    try:
        arr = np.broadcast_to(arr, shape)
    except ValueError:
        raise ValueError(f"`{name}` must be a scalar, one value per channel ({shape[1]},) or {shape}, got shape {np.shape(value)}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"`{name}` must be finite and > 0, got {value!r}")
    return arr


@dataclass(frozen=True)
class _Stats:
    """The time reductions of one series, (B, k) each (see :func:`fosmc.kernels.metrics.channel_stats`)."""

    sq: np.ndarray
    ab: np.ndarray
    tv: np.ndarray
    peak: np.ndarray
    last_out: np.ndarray
    first_in: np.ndarray
    nan_any: np.ndarray
    nan_to_first: np.ndarray


def _stats(values: np.ndarray, t: np.ndarray, window: tuple[int, int] | None = None, after: int = 0,
           level: np.ndarray | None = None) -> _Stats:
    """One pass over ``values`` (n_t, B, k): integrals over ``window``, max from ``after``, band ``level``."""
    from fosmc.kernels.metrics import channel_stats

    i0, i1 = window if window is not None else (0, values.shape[0])
    level = np.full(values.shape[1:], np.inf) if level is None else np.ascontiguousarray(level, dtype=float)
    return _Stats(*channel_stats(np.ascontiguousarray(t, dtype=float), values, i0, i1, after, level))


def _after(t: np.ndarray, after) -> int:
    """Index of the first sample with t ≥ ``after`` (to the grid tolerance)."""
    after = _check_time("after", after)
    i0 = int(np.searchsorted(t, after - _tolerance(t), side="left"))
    if i0 >= t.shape[0]:
        raise ValueError(f"`after` must not exceed the final time {float(t[-1])!r}, got {after!r}")
    return i0


def _settle(t: np.ndarray, values: np.ndarray, level: np.ndarray, st: _Stats) -> np.ndarray:
    """Settling times (B, k) from the last sample outside the band (see :func:`settling_time`)."""
    n = values.shape[0]
    any_out = st.last_out >= 0
    last = np.where(any_out, st.last_out, n - 1)
    nxt = np.minimum(last + 1, n - 1)
    a_last = np.abs(np.take_along_axis(values, last[None], axis=0)[0])
    a_next = np.abs(np.take_along_axis(values, nxt[None], axis=0)[0])
    drop = a_last - a_next
    with np.errstate(invalid="ignore"):  # inf − inf in a diverged channel: masked below
        frac = np.clip((a_last - level) / np.where(drop > 0, drop, 1.0), 0.0, 1.0)
    ts = t[last] + frac * (t[nxt] - t[last])
    ts = np.where(any_out, np.where(last == n - 1, np.inf, ts), t[0])
    return np.where(st.nan_any, np.nan, ts)


# ---------------------------------------------------------------------- error metrics
def ise(result: Result, name: str = "error", t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Integral of the squared signal per channel, ``∫ e_i² dt``.

    Parameters
    ----------
    result : Result
    name : str
        Series to integrate (default the tracking error χ̄ = χ_d − χ).
    t_start, t_end : float, optional
        Integration window in s (default the whole horizon).

    Returns
    -------
    (B, k) array
        In (unit of the series)²·s; NaN for failed runs.

    References
    ----------
    .. [2] Åström & Murray, Feedback Systems, Section 5.3.
    """
    return _fail_nan(_stats(_channels(result, name), result.t, _window(result, t_start, t_end)).sq, result)


def iae(result: Result, name: str = "error", t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Integral of the absolute signal per channel, ``∫ |e_i| dt``.

    The trapezoid on |e| is only first-order accurate across a sign change of e.

    Returns
    -------
    (B, k) array
        In (unit of the series)·s; NaN for failed runs.
    """
    return _fail_nan(_stats(_channels(result, name), result.t, _window(result, t_start, t_end)).ab, result)


def l2_norm(
    result: Result,
    name: str = "error",
    t_start: float | None = None,
    t_end: float | None = None,
    per_channel: bool = True,
) -> np.ndarray:
    """The L² norm (5.1): ``L²[χ̄] = sqrt( (1/(t_f − t_0)) ∫_{t_0}^{t_f} ‖χ̄‖² dt )``, an RMS value.

    Parameters
    ----------
    result : Result
    name : str
        Series (default the tracking error).
    t_start, t_end : float, optional
        The interval [t_0, t_f] in s (default the whole horizon).
    per_channel : bool
        True (default): one value per channel, ``sqrt(mean of e_i²)``, as the paper's Table 1
        reports L²[χ̄₁] in m and L²[χ̄₂] in rad. False: the norm of the whole vector,
        ``sqrt(Σ_i L²[χ̄_i]²)`` (mixes units when the channels differ).

    Returns
    -------
    (B, k) array, or (B,) if ``per_channel`` is False
        NaN for failed runs.

    References
    ----------
    .. [1] Kumar & Chaudhary 2025, eq. (5.1) and Table 1.
    """
    i0, i1 = _window(result, t_start, t_end)
    duration = float(result.t[i1 - 1] - result.t[i0])
    energy = ise(result, name, t_start, t_end)
    if not per_channel:
        energy = energy.sum(axis=-1)
    return np.sqrt(energy / duration)  # (5.1): the RMS of each error channel over [t_start, t_end]


def max_abs(result: Result, name: str = "error", after: float = 0.0) -> np.ndarray:
    """Largest |value| per channel over the samples with t ≥ ``after``.

    With ``after`` past the transient this is the residual (ultimate) error bound.

    Returns
    -------
    (B, k) array
        NaN for failed runs.
    """
    i0 = _after(result.t, after)
    return _fail_nan(_stats(_channels(result, name), result.t, after=i0).peak, result)


def settling_time(result: Result, band, name: str = "error") -> np.ndarray:
    """The earliest time after which ``|e_i| ≤ band_i`` for good, per channel.

    Parameters
    ----------
    result : Result
    band : float, (k,) or (B, k) array
        Half-width of the band per channel, > 0 (e.g. ``(0.02, 0.02)``: 2 cm on y, 0.02 rad on Θ).
    name : str
        Series (default the tracking error).

    Returns
    -------
    (B, k) array, s
        ``t[0]`` if the signal never leaves the band; ``inf`` if it is outside at the final
        sample (never settles within the horizon); NaN for failed runs or NaN samples.
        Otherwise the last exit is located between the last sample outside the band and the
        next one by linear interpolation of |e|, so a smooth signal's settling time is
        found to O(h²) rather than to the grid spacing h.

    References
    ----------
    .. [2] Åström & Murray, Feedback Systems, Section 5.3.
    """
    values = _channels(result, name)
    level = _thresholds("band", band, values.shape[1:])
    return _fail_nan(_settle(result.t, values, level, _stats(values, result.t, level=level)), result)


def reaching_time(result: Result, threshold, name: str = "r") -> np.ndarray:
    """The first time ``|r_i|`` falls to ``threshold_i`` or below: the end of the reaching phase.

    Parameters
    ----------
    result : Result
    threshold : float, (k,) or (B, k) array
        Level per channel, > 0, in the units of the series (for r of (3.1): m/s on y, rad/s
        on Θ).
    name : str
        Series (default the sliding variable r).

    Returns
    -------
    (B, k) array, s
        ``t[0]`` if already inside at the start; ``inf`` if never; NaN for failed runs or a
        NaN before the first arrival. The crossing is located by linear interpolation of |r|
        between the samples on either side. Later excursions (chattering) do not count; see
        :func:`settling_time` for "stays inside".

    References
    ----------
    .. [3] Utkin, Guldner & Shi, Sliding Mode Control in Electro-Mechanical Systems, Ch. 8.
    """
    t = result.t
    values = _channels(result, name)
    level = _thresholds("threshold", threshold, values.shape[1:])
    st = _stats(values, t, level=level)
    any_in = st.first_in >= 0
    first = np.where(any_in, st.first_in, 0)
    prev = np.maximum(first - 1, 0)
    a_first = np.abs(np.take_along_axis(values, first[None], axis=0)[0])
    a_prev = np.abs(np.take_along_axis(values, prev[None], axis=0)[0])
    drop = a_prev - a_first
    with np.errstate(invalid="ignore"):
        frac = np.clip((a_prev - level) / np.where(drop > 0, drop, 1.0), 0.0, 1.0)
    tr = np.where(first == 0, t[0], t[prev] + frac * (t[first] - t[prev]))
    tr = np.where(any_in, tr, np.inf)
    # A NaN before the arrival (or anywhere, if it never arrives) makes the answer unknown.
    tr = np.where(st.nan_to_first, np.nan, tr)
    return _fail_nan(tr, result)


# ---------------------------------------------------------------------- control effort
def control_energy(
    result: Result, name: str = "tau", t_start: float | None = None, t_end: float | None = None
) -> np.ndarray:
    """Control energy ``∫ ‖τ‖² dt`` summed over the wheels.

    Returns
    -------
    (B,) array
        N²·m²·s for wheel torques; NaN for failed runs.
    """
    return ise(result, name, t_start, t_end).sum(axis=-1)


def chattering(result: Result, name: str = "tau", t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Total variation ``Σ_n |τ_{n+1} − τ_n|`` of each wheel torque: a chattering index.

    For a smooth torque it converges to ``∫ |τ̇| dt`` as the grid is refined. For a chattering
    torque (switching every sample or two between ±P₂) it grows with the number of samples,
    roughly as 2 P₂ per switch, so it is **grid-dependent**: compare runs on the same control
    period only.

    Returns
    -------
    (B, k) array
        N·m for wheel torques; NaN for failed runs.

    References
    ----------
    .. [3] Utkin, Guldner & Shi, Sliding Mode Control in Electro-Mechanical Systems, Ch. 8.
    """
    return _fail_nan(_stats(_channels(result, name), result.t, _window(result, t_start, t_end)).tv, result)


def peak_torque(result: Result, name: str = "tau") -> np.ndarray:
    """Largest |τ| over the wheels and the whole horizon.

    Returns
    -------
    (B,) array
        N·m; NaN for failed runs.
    """
    return _fail_nan(np.max(_stats(_channels(result, name), result.t).peak, axis=1), result)


# ---------------------------------------------------------------------- summary
def _suffixes(result: Result, name: str, k: int) -> tuple[str, ...]:
    labels = result.components(name)
    return labels if len(labels) == k else tuple(str(i) for i in range(k))


def summary(result: Result, settle: float | None = None, band=None, reach=None) -> dict[str, np.ndarray]:
    """A flat table of scalar metrics per run, keyed as in :data:`METRICS`.

    Parameters
    ----------
    result : Result
        Must hold ``error``; the torque metrics need ``tau`` and are left out without it.
    settle : float, optional
        Length of the settling window in s, counted from ``t[0]``: ``max_after_settle_*``
        looks at t ≥ t[0] + settle. Default :data:`DEFAULT_SETTLE` = 2 s (the paper's
        errors converge within about a second), capped at half the horizon so a short run
        still has a window. A fixed time, not a fraction of the horizon, keeps runs of
        different lengths comparable.
    band : float or (k,) array, optional
        Settling band per error channel; default :data:`DEFAULT_BAND` = (0.01 m, 0.01 rad).
    reach : float or (k,) array, optional
        Threshold on |r| for ``reaching_time_*``; those keys appear only when it is given
        and the result holds ``r``.

    Returns
    -------
    dict of str to (B,) arrays
        ``l2_<c>``, ``ise_<c>``, ``iae_<c>``, ``max_after_settle_<c>``, ``settling_time_<c>``
        for each error channel c (``y``, ``theta``); ``control_energy``, ``chattering_<w>``
        for each wheel w (``right``, ``left``), ``peak_torque``; ``reaching_time_<c>``.
        L² is over the whole horizon, as in the paper's Table 1. NaN for failed runs. A full-pose
        run (``pose_error`` recorded, no ``error``) gets :func:`pose_summary` instead
        (:data:`POSE_METRICS`; ``settle`` is its transient, ``band`` and ``reach`` do not apply).
    """
    if "error" not in result and "pose_error" in result:  # a full-pose run (a plane path): its own table
        return pose_summary(result, settle)
    t = result.t
    horizon = float(t[-1] - t[0])
    if settle is None:
        settle = min(DEFAULT_SETTLE, 0.5 * horizon)
    settle = _check_time("settle", settle)
    if not 0 <= settle <= horizon:
        raise ValueError(f"`settle` must lie in [0, {horizon!r}] s (the horizon), got {settle!r}")
    k = _channels(result, "error").shape[2]
    if band is None:
        band = DEFAULT_BAND if k == len(DEFAULT_BAND) else DEFAULT_BAND[0]
    labels = _suffixes(result, "error", k)

    out: dict[str, np.ndarray] = {}

    def put(prefix: str, values: np.ndarray, names: tuple[str, ...]) -> None:
        for j, c in enumerate(names):
            out[f"{prefix}_{c}"] = values[:, j]

    # One pass per series (the functions above each make their own).
    errors = _channels(result, "error")
    level = _thresholds("band", band, errors.shape[1:])
    st = _stats(errors, t, _window(result, None, None), after=_after(t, float(t[0]) + settle), level=level)
    energy = _fail_nan(st.sq, result)
    put("l2", np.sqrt(energy / horizon), labels)
    put("ise", energy, labels)
    put("iae", _fail_nan(st.ab, result), labels)
    put("max_after_settle", _fail_nan(st.peak, result), labels)
    put("settling_time", _fail_nan(_settle(t, errors, level, st), result), labels)
    if "tau" in result:
        tau = _stats(_channels(result, "tau"), t, _window(result, None, None))
        out["control_energy"] = _fail_nan(tau.sq, result).sum(axis=-1)
        tv = _fail_nan(tau.tv, result)
        put("chattering", tv, _suffixes(result, "tau", tv.shape[1]))
        out["peak_torque"] = _fail_nan(np.max(tau.peak, axis=1), result)
    if reach is not None and "r" in result:
        rt = reaching_time(result, reach)
        put("reaching_time", rt, _suffixes(result, "r", rt.shape[1]))
    return out


def pose_summary(result: Result, settle: float | None = None) -> dict[str, np.ndarray]:
    """A flat table of scalar metrics per run of a full-pose run, keyed as in :data:`POSE_METRICS`.

    Parameters
    ----------
    result : Result
        Must hold ``pose_error`` (n_t, B, 3), ``position_error`` and ``cross_track`` (n_t, B);
        the torque metrics need ``tau``, ``peak_grip`` needs ``traction`` or ``grip_used``.
    settle : float, optional
        The transient in s, counted from ``t[0]``: the ``rms_*`` and ``max_*`` keys look at
        t ≥ t[0] + settle. Default :data:`DEFAULT_POSE_SETTLE`, capped at half the horizon.

    Returns
    -------
    dict of str to (B,) arrays
        ``l2_x``, ``l2_y``, ``l2_theta`` over the whole horizon (the RMS of (5.1) per channel);
        ``rms_position``, ``max_position``, ``rms_heading``, ``rms_cross_track``,
        ``max_cross_track`` after the transient; the torque metrics of :func:`summary`. NaN for
        failed runs.

    References
    ----------
    .. [1] Kumar & Chaudhary 2025, eq. (5.1).
    .. [2] Y. Kanayama et al., Proc. IEEE ICRA 1990 (the pose error in the robot frame).
    """
    t = result.t
    horizon = float(t[-1] - t[0])
    if settle is None:
        settle = min(DEFAULT_POSE_SETTLE, 0.5 * horizon)
    settle = _check_time("settle", settle)
    if not 0 <= settle < horizon:
        raise ValueError(f"`settle` must lie in [0, {horizon!r}) s (the horizon), got {settle!r}")
    out: dict[str, np.ndarray] = {}
    whole = _window(result, None, None)
    late = _window(result, float(t[0]) + settle, None)
    late_duration = float(t[late[1] - 1] - t[late[0]])
    after = late[0]
    errors = _channels(result, "pose_error")
    st = _stats(errors, t, whole)
    for j, c in enumerate(("x", "y", "theta")):
        out[f"l2_{c}"] = _fail_nan(np.sqrt(st.sq[:, j] / horizon), result)
    heading = _stats(errors[:, :, 2:3], t, late)
    out["rms_heading"] = _fail_nan(np.sqrt(heading.sq[:, 0] / late_duration), result)
    for name, key in (("position_error", "position"), ("cross_track", "cross_track")):
        st = _stats(_channels(result, name), t, late, after=after)
        out[f"rms_{key}"] = _fail_nan(np.sqrt(st.sq[:, 0] / late_duration), result)
        out[f"max_{key}"] = _fail_nan(st.peak[:, 0], result)
    if "tau" in result:
        tau = _stats(_channels(result, "tau"), t, whole)
        out["control_energy"] = _fail_nan(tau.sq, result).sum(axis=-1)
        tv = _fail_nan(tau.tv, result)
        for j, c in enumerate(_suffixes(result, "tau", tv.shape[1])):
            out[f"chattering_{c}"] = tv[:, j]
        out["peak_torque"] = _fail_nan(np.max(tau.peak, axis=1), result)
    grip = "traction" if "traction" in result else ("grip_used" if "grip_used" in result else None)
    if grip is not None:
        out["peak_grip"] = _fail_nan(np.max(_stats(_channels(result, grip), t, whole).peak, axis=1), result)
    return out
