"""Monte Carlo draws: one concrete scenario per run from a scenario's ``[uncertainty]`` table.

A Monte Carlo study runs the same scenario N times, each run with its own plant, disturbance,
initial error and sensor noise drawn from the distributions the scenario declares::

    [uncertainty]
    mass = [-0.2, 0.3]                 # uniform on [lo, hi]
    viscous_v = [0.0, 2.0]
    disturbance_scale = [0.5, 1.5]
    disturbance_phase = [0.0, 6.283185307179586]
    initial_error_theta = {kind = "normal", mean = 0.3, std = 0.1, range = [0.0, 0.6]}

**How each draw enters the run** (the base is the scenario, or a sweep's grid point):

=============================================  ==================================================
entry                                          effect on the run's scenario
=============================================  ==================================================
``mass``, ``inertia``, ``wheel_radius``        *set* ``mismatch.<name>`` = δ (true = nominal × (1 + δ))
``viscous_v``, ``viscous_omega``,              *set* ``friction.<name>`` (absolute, SI)
``coulomb_v``, ``coulomb_omega``
``disturbance_scale`` s                        *multiply* every term's ``amplitude`` (sinusoid, step,
                                               decaying) and ``std`` (noise) by s
``disturbance_frequency_scale`` f              *multiply* the ``frequency`` of sinusoid and decaying
                                               terms by f (a noise term's ``cutoff`` is structural
                                               and stays)
``disturbance_phase`` φ                        *add* φ to every channel of every sinusoid's ``phase``
                                               (one φ per run keeps the channels' relative phases,
                                               e.g. the rotating force of the paper scenario)
``initial_error_y``, ``initial_error_theta``   *set* ``initial.error.0`` / ``.1``
``initial_error_rate_y``, ``..._theta``        *set* ``initial.error_rate.0`` / ``.1``
``noise_chi_y``, ``noise_chi_theta``,          *set* ``sensor.noise_chi.0`` / ``.1`` and
``noise_chi_dot_y``, ``noise_chi_dot_theta``   ``sensor.noise_chi_dot.0`` / ``.1``
``initial_offset_x``, ``_y``, ``_theta``       *set* ``initial.offset.0`` / ``.1`` / ``.2`` (a plane path)
=============================================  ==================================================

The run's scenario is the base with these overrides applied by
:func:`fosmc.config.apply_overrides` (so it is validated like any scenario), ``seed`` replaced
by the run's own seed and ``uncertainty`` removed (a run is a concrete draw). No draw touches
a structural field (:data:`fosmc.problem.STRUCTURAL_PATHS`), so all runs of one base share
its :func:`fosmc.problem.batch_key`.

**Randomness.** Run ``i`` of master seed ``S`` depends on ``(S, i)`` only — never on the
chunk, batch, worker or executor that simulates it:

* its scenario seed (which seeds its disturbance-noise and sensor-noise streams through
  :func:`fosmc.problem.run_seed`) is the first 63 bits of
  ``SeedSequence([S, i]).generate_state(1, uint64)``;
* entry ``name`` is drawn from its own generator
  ``default_rng(SeedSequence([S, i], spawn_key=(crc32(name),)))`` — a child of the same
  ``SeedSequence([S, i])`` — so adding or removing one entry leaves the other draws unchanged.

``uniform``: ``lo + (hi − lo) u`` with ``u = rng.random()``. ``normal`` truncated to
``[lo, hi]``: inverse-CDF sampling, ``μ + σ Φ⁻¹(Φ(a) + u (Φ(b) − Φ(a)))`` with
``a = (lo − μ)/σ``, ``b = (hi − μ)/σ`` (one uniform per draw, no rejection loop), clipped
to ``[lo, hi]`` against rounding.

References
----------
.. [1] NumPy documentation, "Parallel random number generation" (SeedSequence, spawn keys),
   https://numpy.org/doc/stable/reference/random/parallel.html
.. [2] L. Devroye, *Non-Uniform Random Variate Generation*, Springer, 1986, §II.2
   (inversion method; truncated distributions by inversion).
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np
from scipy.special import ndtr, ndtri

from fosmc.config import Distribution, Scenario, UncertaintySettings, apply_overrides

__all__ = ["UNCERTAIN_FIELDS", "draw", "draw_overrides", "replaced_paths", "run_scenario", "run_seed_of"]

#: Entries of ``[uncertainty]`` that *set* a scenario field, with the dotted path they set.
_SETS: dict[str, str] = {
    "mass": "mismatch.mass",
    "inertia": "mismatch.inertia",
    "wheel_radius": "mismatch.wheel_radius",
    "viscous_v": "friction.viscous_v",
    "viscous_omega": "friction.viscous_omega",
    "coulomb_v": "friction.coulomb_v",
    "coulomb_omega": "friction.coulomb_omega",
    "initial_error_y": "initial.error.0",
    "initial_error_theta": "initial.error.1",
    "initial_error_rate_y": "initial.error_rate.0",
    "initial_error_rate_theta": "initial.error_rate.1",
    "noise_chi_y": "sensor.noise_chi.0",
    "noise_chi_theta": "sensor.noise_chi.1",
    "noise_chi_dot_y": "sensor.noise_chi_dot.0",
    "noise_chi_dot_theta": "sensor.noise_chi_dot.1",
    "initial_offset_x": "initial.offset.0",
    "initial_offset_y": "initial.offset.1",
    "initial_offset_theta": "initial.offset.2",
}
#: Entries that scale or shift the disturbance terms (relative to the base's values).
_DISTURBANCE = ("disturbance_scale", "disturbance_frequency_scale", "disturbance_phase")

#: Every entry of ``[uncertainty]``, in schema order (the order of the ``draw.*`` columns).
UNCERTAIN_FIELDS: tuple[str, ...] = tuple(UncertaintySettings.model_fields)


def run_seed_of(master_seed: int, run_index: int) -> int:
    """The scenario seed of run ``run_index`` of a study with ``master_seed`` (63 bits, >= 0).

    Not :func:`fosmc.problem.run_seed`, on purpose: that one derives a *stream* seed inside
    one run from ``SeedSequence([seed, stream, index])``; this one derives a *run's* scenario
    seed from ``SeedSequence([master_seed, run_index])`` — the same sequence whose spawned
    children draw the run's ``[uncertainty]`` values (:func:`draw`). The two agree
    numerically only by an accident of SeedSequence's zero padding of short entropy, and
    not for large arguments (e.g. ``master_seed`` and ``run_index`` both >= 2³²). Changing
    this derivation would change every Monte Carlo number, so it stays as it is.
    """
    state = np.random.SeedSequence([int(master_seed), int(run_index)]).generate_state(1, dtype=np.uint64)[0]
    return int(state >> np.uint64(1))


def _sample(dist: Distribution, rng: np.random.Generator) -> float:
    lo, hi = dist.range
    u = float(rng.random())
    if lo == hi:
        return float(lo)
    if dist.kind == "uniform":
        value = lo + (hi - lo) * u
    else:
        mu, sigma = dist.mean, dist.std
        a, b = ndtr((lo - mu) / sigma), ndtr((hi - mu) / sigma)
        value = mu + sigma * float(ndtri(a + u * (b - a)))
    return float(min(max(value, lo), hi))


def draw(uncertainty: UncertaintySettings | None, master_seed: int, run_index: int) -> dict[str, float]:
    """The values of run ``run_index``: one per entry present in ``uncertainty``, in schema order."""
    if uncertainty is None:
        return {}
    out: dict[str, float] = {}
    entropy = [int(master_seed), int(run_index)]
    for name in UNCERTAIN_FIELDS:
        dist = getattr(uncertainty, name)
        if dist is None:
            continue
        child = np.random.SeedSequence(entropy, spawn_key=(zlib.crc32(name.encode()),))
        out[name] = _sample(dist, np.random.default_rng(child))
    return out


def draw_overrides(base: Scenario, values: dict[str, float]) -> dict[str, Any]:
    """Dotted-path overrides that turn ``base`` into the run with these drawn ``values``."""
    overrides: dict[str, Any] = {}
    for name, value in values.items():
        if name in _SETS:
            overrides[_SETS[name]] = value
    scale = values.get("disturbance_scale")
    fscale = values.get("disturbance_frequency_scale")
    phase = values.get("disturbance_phase")
    for k, term in enumerate(base.disturbance.terms):
        prefix = f"disturbance.terms.{k}"
        if scale is not None:
            field = "std" if term.kind == "noise" else "amplitude"
            overrides[f"{prefix}.{field}"] = [scale * a for a in getattr(term, field)]
        if fscale is not None and term.kind in ("sinusoid", "decaying"):
            overrides[f"{prefix}.frequency"] = [fscale * f for f in term.frequency]
        if phase is not None and term.kind == "sinusoid":
            overrides[f"{prefix}.phase"] = [p + phase for p in term.phase]
    return overrides


def replaced_paths(uncertainty: UncertaintySettings | None) -> tuple[str, ...]:
    """Scenario paths whose value a draw *replaces* (a sweep must not also set them)."""
    if uncertainty is None:
        return ()
    return tuple(path for name, path in _SETS.items() if getattr(uncertainty, name) is not None)


def run_scenario(base: Scenario, master_seed: int, run_index: int) -> tuple[Scenario, dict[str, float]]:
    """Run ``run_index`` of a Monte Carlo study of ``base``: its scenario and its drawn values.

    The uncertainty table is read from ``base`` (see the module docstring for what each entry
    does). Raises :class:`fosmc.config.ScenarioError` if a draw makes an invalid scenario.
    """
    values = draw(base.uncertainty, master_seed, run_index)
    overrides = draw_overrides(base, values)
    overrides["seed"] = run_seed_of(master_seed, run_index)
    overrides["uncertainty"] = None
    return apply_overrides(base, overrides), values
