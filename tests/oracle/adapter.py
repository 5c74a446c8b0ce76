"""The one place that reads a shipped controller's internal state.

The oracle tests compare the sliding variable r and the weight estimate Ĥ of the shipped
controllers with the oracle's. Those live in the shipped controller's state object, whose
layout is an implementation detail (numpy attributes today, perhaps a compiled kernel's
arrays tomorrow). **If the state layout changes, update :func:`shipped_internals` and
nothing else**: every test goes through it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["shipped_internals"]


def shipped_internals(controller, state) -> tuple[np.ndarray, np.ndarray | None]:
    """The sliding variable and the network weights held in a shipped controller's state.

    Parameters
    ----------
    controller : fosmc.controllers.Controller
        The shipped controller (unused today; there for layouts that need it).
    state : the object its ``init``/``step`` returned

    Returns
    -------
    r : (B, 2) array
        The sliding variable of the last step: r of (3.1) for the proposed family, s for NTSMC.
    H : (B, N, 2) array or None
        Ĥ after the last step's update (4.1), i.e. the weights the next step will use; None for
        controllers without a network (NTSMC, ``proposed_no_nn``).
    """
    r = np.array(state.r, dtype=float, copy=True)
    weights = getattr(state, "weights", None)
    return r, (None if weights is None else np.array(weights, dtype=float, copy=True))
