"""What the paper reports, and the fixed settings of its reproduction (a leaf module: no fosmc imports).

Table 1's rows and numbers, the columns of ``table1.*``, and the horizons and tolerances of
:mod:`fosmc.experiments.reproduction.reproduce`. The report (:mod:`fosmc.experiments.reproduction.report`) and the reproduction both
read them from here, so neither imports the other for them.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, Section 5, Table 1.
"""

from __future__ import annotations

__all__ = [
    "EFFORT_SCALES",
    "MAIN_CONTROLLERS",
    "NTSMC_L2_ONLY_GAIN",
    "PHASE_SPLIT",
    "PAPER_TABLE1",
    "QUICK_FINAL",
    "QUICK_INTEGRATOR_FINAL",
    "STEP_TOLERANCE",
    "TABLE_COLUMNS",
    "csv_name",
]

#: Table 1's rows, in the paper's order.
MAIN_CONTROLLERS = ("ntsmc", "proposed_delta0", "proposed")

#: The paper's Table 1: L²[χ̄₁] in m and L²[χ̄₂] in rad (Kumar & Chaudhary 2025, Table 1).
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "ntsmc": {"l2_y": 0.0576, "l2_theta": 0.0836},
    "proposed_delta0": {"l2_y": 0.1904, "l2_theta": 0.6833},
    "proposed": {"l2_y": 0.0100, "l2_theta": 0.0150},
}

#: Horizon of ``--quick``, s: long enough for the transient, short enough for ≤ 10 s.
QUICK_FINAL = 3.0

#: Horizon of the RK4/RK45 comparison in quick mode, s (RK45 is several times slower than RK4).
QUICK_INTEGRATOR_FINAL = 0.5

#: The matched-effort probe: the existing controller (NTSMC) again with its gains K and β both
#: scaled by each factor, so that its control energy ∫‖τ‖² dt brackets the proposed controller's
#: (on ``paper``: 22 and 49 N²·m²·s against 39; issue 16). A ranking that survives the larger
#: effort does not rest on the effort.
EFFORT_SCALES = (2.0, 3.0)

#: NTSMC's switching gain K from the exploratory tuning for L² alone, without the chattering price
#: (docs/reproduction.md §4, "what happens without it"); β and p/q as the scenario's.
NTSMC_L2_ONLY_GAIN = (15.0, 9.5)

#: Where the report splits a run into transient and steady state, s: the transient window of
#: Figures 1–4 (:data:`fosmc.plots.TRANSIENT`); every controller of ``paper`` has settled by
#: then (NTSMC, the slowest, at 1.9 s). Capped at half the horizon.
PHASE_SPLIT = 3.0

#: h and h/2 must give L² within this relative difference (the issue's 2 %).
STEP_TOLERANCE = 0.02

#: Columns of ``table1.*``: key in :func:`fosmc.metrics.summary`, header, unit, and the
#: column name of ``table1.csv`` (ASCII, unit in the name, so every column is one number).
TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("l2_y", "L²[χ̄₁]", "m"),
    ("l2_theta", "L²[χ̄₂]", "rad"),
    ("peak_torque", "peak |τ|", "N·m"),
    ("control_energy", "∫‖τ‖² dt", "N²·m²·s"),
    ("chattering_right", "TV[τ_R]", "N·m"),
    ("chattering_left", "TV[τ_L]", "N·m"),
)

#: ``table1.csv`` column names, by key (units spelled in ASCII: ``N2m2s`` is N²·m²·s).
_CSV_NAMES = {
    "l2_y": "L2_y_m",
    "l2_theta": "L2_theta_rad",
    "peak_torque": "peak_torque_Nm",
    "control_energy": "control_energy_N2m2s",
    "chattering_right": "TV_tau_R_Nm",
    "chattering_left": "TV_tau_L_Nm",
    "paper_l2_y": "paper_L2_y_m",
    "paper_l2_theta": "paper_L2_theta_rad",
}


def csv_name(key: str) -> str:
    """The ``table1.csv`` column of a Table 1 key (``l2_y`` → ``L2_y_m``)."""
    return _CSV_NAMES[key]
