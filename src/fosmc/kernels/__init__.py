"""Compiled kernels of the hot path (numba), one implementation of each equation.

=====================  ===================================================================
module                 holds
=====================  ===================================================================
``_jit``               the one ``njit`` used here (``cache=True``, no fastmath) and the cache
                       folder rule for read-only installs
``fractional``         streaming Grünwald–Letnikov sums: full, short memory, fast (SOE)
``rbf``                the RBF features (3.7), output Ĥᵀξ and update law (4.1)
``plant``              the (v, ω) plant right-hand side, RK4 under zero-order hold, the chart
``controllers``        one control step of each shipped controller, per run
``loop``               the closed loop over a block of control periods, per run
=====================  ===================================================================

Conventions. A batch is a loop over runs inside a kernel; B = 1 is a batch of one. A run's
arithmetic never depends on B or on the other runs (no reduction across runs, no BLAS), so
a run gives the same bits alone, in any batch, in any chunk. No ``fastmath``: LLVM then
neither reassociates sums nor fuses multiply-adds, and the bits are those the loops spell.
"""
