"""Golden values: the quick-mode Table 1, pinned to 6 significant digits.

Produced with this exact computation (what ``fosmc reproduce paper --quick`` puts in its
Table 1: the paper scenario with ``time.final = 3.0`` (reproduce.QUICK_FINAL), each main
controller simulated alone, ``fosmc.metrics.summary``'s ``l2_y``, ``l2_theta`` and
``peak_torque``), on main at b60ea09 (numpy 2.4.6, scipy 1.17.1, x86-64), printed with repr;
compared with rtol 1e-6, i.e. pinned to 6 significant digits (the digits beyond are kept only so
the comparison does not depend on where rounding falls). The proposed controllers' peak torque
is the actuator limit (the raw-GL spike saturates at t = 0).

The paper's tuned gains let P₁r dominate u, so a change to the network barely moves the quick
Table 1. A second golden case, :data:`NETWORK_GOLDEN`, pins the proposed controller at gains
where the network carries most of u after the first second (the oracle's
``tests/oracle/test_oracle.py:NETWORK_GAINS`` with the shipped ``fast`` derivative over 3 s;
computed on this branch, 2026-12-21, with the same computation as above), and asserts that it
does: with ``Ĥᵀξ`` dropped from (3.10) or the sign of (4.1) reversed, these numbers move by
far more than the tolerance (``python tests/oracle/mutants.py``).

A change to these numbers must be a conscious, explained act: if a commit moves them, say in
that commit why (a fixed bug, a changed default, a new discretisation), check the new values
against the oracle tests (tests/oracle) and the paper, then update them here.
Not to be "fixed" by loosening the tolerance.
"""

import numpy as np
import pytest

from fosmc.config import load_scenario
from fosmc.experiments.reproduction.reproduce import MAIN_CONTROLLERS, QUICK_FINAL
from fosmc.metrics import summary
from fosmc.simulation import simulate

# controller: (L²[χ̄₁] m, L²[χ̄₂] rad, peak |τ| N·m)
GOLDEN = {
    "ntsmc": (0.1330605374548615, 0.13110056811081852, 0.7002506344268961),
    "proposed_delta0": (0.06846192445375933, 0.05867883514847752, 10.0),
    "proposed": (0.06863027117034068, 0.058402392820945025, 10.0),
}


def test_quick_mode_is_three_seconds():
    assert QUICK_FINAL == 3.0 and tuple(MAIN_CONTROLLERS) == tuple(GOLDEN)


@pytest.mark.parametrize("name", list(GOLDEN))
def test_quick_table1_golden(name):
    scenario = load_scenario("paper").replace({"time.final": QUICK_FINAL})
    result = simulate(scenario, name, record=("error", "tau"))
    assert result.all_success, result.message
    s = summary(result)
    got = (float(s["l2_y"][0]), float(s["l2_theta"][0]), float(s["peak_torque"][0]))
    assert got == pytest.approx(GOLDEN[name], rel=1e-6, abs=0), f"{name}: Table 1 (quick) moved: {got!r}"


#: Gains where the network matters (``tests/oracle/test_oracle.py:NETWORK_GAINS`` without its
#: ``full`` derivative: the shipped ``fast`` one), over 3 s.
NETWORK_CASE = {
    "time.final": 3.0,
    "controller.derivative.initial": "caputo",
    "initial.error": [0.05, 0.05],
    "controller.A": [5.0, 5.0],
    "controller.P1": [10.0, 10.0],
    "controller.P2": [0.05, 0.05],
    "controller.Q": [5.0, 5.0],
    "controller.network.learning_rate": 500.0,
}
#: proposed at NETWORK_CASE: (L²[χ̄₁] m, L²[χ̄₂] rad, peak |τ| N·m).
NETWORK_GOLDEN = (0.02058362605243865, 0.01706268689568892, 0.2167582297944052)


def test_network_golden():
    scenario = load_scenario("paper").replace(NETWORK_CASE)
    result = simulate(scenario, "proposed", record=("error", "tau", "u", "h_hat"))
    assert result.all_success, result.message
    s = summary(result)
    got = (float(s["l2_y"][0]), float(s["l2_theta"][0]), float(s["peak_torque"][0]))
    assert got == pytest.approx(NETWORK_GOLDEN, rel=1e-6, abs=0), f"network case moved: {got!r}"
    # The teeth: after the first second Ĥᵀξ is most of u in both channels (RMS), so the network's
    # terms cannot change without moving the numbers above.
    late = result.t >= 1.0
    rms = lambda v: np.sqrt(np.mean(v[late, 0] ** 2, axis=0))  # noqa: E731
    assert np.all(rms(result["h_hat"]) >= 0.5 * rms(result["u"])), rms(result["h_hat"]) / rms(result["u"])
