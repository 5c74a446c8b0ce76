"""Compiled kernels of the hot path (numba), one implementation of each equation.

=====================  ===================================================================
module                 holds
=====================  ===================================================================
``_jit``               the one ``njit`` used here (``cache=True``, no fastmath)
``fractional``         streaming Grünwald–Letnikov sums: full, short memory, fast (SOE)
``rbf``                the RBF features (3.7), output Ĥᵀξ and update law (4.1)
``plant``              the (v, ω) plant right-hand side, RK4 under zero-order hold, the chart
``disturbance``        τ_d(t) at any time (for the adaptive integrator)
``dp45``               Dormand–Prince RK45 with scipy's error control, one period
``controllers``        one control step of each shipped controller, per run (the loop contract)
``chart_model``        the nominal chart model (2.6) inverted (computed torque) and applied
``chart``              the paper's task: measure, stop test, torque map on χ = [y, Θ]
``pose``               the full-pose task of a plane path: measure, stop test, τ = (r_w/2)[F ± M/R]
``kinematic``          the pose controllers' kinematic layer: Kanayama's pose error and velocity law
``model_plant``        fosmc's plant for the loop: RK4 (``model_plant_rk45``: Dormand–Prince)
``stops``              the stop reasons, one enum
``chassis``            the MuJoCo robot's chassis: measurement and friction/τ_d wrench per step
``contract_loop``      the closed loop over a block of control periods, per run, any task/plant/step
``specialise``         one generated, cached loop per (task, plant, controller step)
``metrics``            the time reductions of :mod:`fosmc.metrics`, one pass per series
=====================  ===================================================================

Conventions. A batch is a loop over runs inside a kernel; B = 1 is a batch of one. A run's
arithmetic never depends on B or on the other runs (no reduction across runs, no BLAS), so
a run gives the same bits alone, in any batch, in any chunk. No ``fastmath``: LLVM then
neither reassociates sums nor fuses multiply-adds, and the bits are those the loops spell.

Cache. Compiled code is cached on disk in a per-user folder named after a hash of these
sources (:data:`CACHE_DIR`), so a read-only install works, workers load instead of
compiling, and an edited kernel never runs beside a stale cached caller.
"""

import hashlib as _hashlib
import os as _os
import tempfile as _tempfile
from pathlib import Path as _Path

import numba as _numba

__all__ = ["CACHE_DIR", "source_hash"]


def source_hash(folder: str | _os.PathLike | None = None) -> str:
    """A hash of every kernel source file (and the numba version): the name of the cache folder.

    numba keys a cached function on its own file only, so a caller in ``contract_loop.py`` compiled
    against an older ``rbf.py`` would be loaded from the cache after ``rbf.py`` changed (a
    stale kernel, found by the oracle's mutation check). One folder per source state makes any
    edit recompile everything."""
    h = _hashlib.sha256(_numba.__version__.encode())
    for path in sorted(_Path(folder or _Path(__file__).parent).glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    """``$NUMBA_CACHE_DIR/fosmc-kernels-<hash>``, else ``$XDG_CACHE_HOME`` (or ``~/.cache``)
    ``/fosmc/kernels-<hash>``, else the temporary folder: a user folder whatever the install
    (a read-only site-packages included), shared by every process of this user (spawned and
    Dask workers load the code, they do not recompile it)."""
    name = f"kernels-{source_hash()}"
    user = _os.environ.get("NUMBA_CACHE_DIR")
    base = _os.path.join(user, "fosmc") if user else _os.path.join(
        _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache"), "fosmc")
    for folder in (_os.path.join(base, name), _os.path.join(_tempfile.gettempdir(), f"fosmc-{_os.getuid()}", name)):
        try:
            _os.makedirs(folder, exist_ok=True)
            _tempfile.TemporaryFile(dir=folder).close()
            return folder
        except OSError:
            continue
    return ""  # nowhere writable: numba compiles in memory


#: Where this install's compiled kernels are cached (see :func:`_cache_dir`).
CACHE_DIR = _cache_dir()

# numba reads its cache folder when a function is decorated: point it at CACHE_DIR while the
# kernel modules are decorated, then give the setting back (other libraries keep theirs).
_previous = _numba.config.CACHE_DIR
_numba.config.CACHE_DIR = CACHE_DIR
try:
    from fosmc.kernels import (  # noqa: E402,F401
        chart,
        chart_model,
        chassis,
        contract_loop,
        controllers,
        disturbance,
        dp45,
        fractional,
        kinematic,
        metrics,
        model_plant,
        model_plant_rk45,
        plant,
        pose,
        rbf,
        stops,
    )
finally:
    _numba.config.CACHE_DIR = _previous
