"""Benchmark of ``fosmc reproduce`` end to end, cold and warm, with its phase breakdown (issue 17).

The command is run as the user runs it — ``fosmc reproduce --quiet --out DIR`` in a fresh
process, 2 workers (the default), single-threaded BLAS — three times, with a kernel cache of
its own (``XDG_CACHE_HOME`` pointed at an empty folder, so the user's cache is neither used
nor touched): first **cold** (every kernel compiled, as on a fresh install), then ``--quick``
and the full command again **warm**. Reported: the wall time measured around each process,
the CPU time of the process and its workers, the phases the warm command records in
``report.json`` (``timing``), each report section's wall and CPU time and the regimes
section's own split (maps per scenario, Monte Carlo claims), against issue 17's targets
(warm ≤ 25 s, cold ≤ 90 s). Measured once (the three runs take about three minutes).
``run()`` returns a markdown section; see ``benchmarks/run.py``.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 25.0
COLD_TARGET_S = 90.0


def _fosmc(*args: str, cache: Path) -> tuple[float, float]:
    """Run ``fosmc ARGS`` in a new process with its kernel cache under ``cache``; (wall, CPU of it and its children) in s."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               XDG_CACHE_HOME=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)  # it would take precedence over XDG_CACHE_HOME
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from fosmc.cli import app; app()", *args], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _verdict(wall: float, target: float) -> str:
    return "met" if wall <= target else f"missed by {wall - target:.1f} s ({wall / target:.2f}× the target)"


def run() -> str:
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        cold, cold_cpu = _fosmc("reproduce", "--quiet", "--out", str(Path(tmp) / "cold"), cache=cache)
        shutil.rmtree(Path(tmp) / "cold")
        quick, _ = _fosmc("reproduce", "--quick", "--quiet", "--out", str(Path(tmp) / "quick"), cache=cache)
        shutil.rmtree(Path(tmp) / "quick")
        wall, cpu = _fosmc("reproduce", "--quiet", "--out", str(Path(tmp) / "full"), cache=cache)
        report = json.loads((Path(tmp) / "full" / "report.json").read_text())
        regimes_path = Path(tmp) / "full" / "regimes.json"
        regimes = json.loads(regimes_path.read_text()) if regimes_path.is_file() else {}
    timing = report["timing"]
    load = os.getloadavg()
    out = ["## reproduce — `fosmc reproduce` end to end, cold and warm", ""]
    out += ["`fosmc reproduce --quiet --out DIR` (paper scenario, full horizon, 2 workers, with the animation and "
            "every report section) in a new process with a kernel cache of its own: first cold (every kernel "
            "compiled, as on a fresh install), then `--quick` and the full command warm.", ""]
    out += ["| what | time |", "|---|---|",
            f"| **cold, whole command (compile included)** | **{cold:.1f} s** (CPU {cold_cpu:.1f} s) |",
            f"| `--quick`, warm | {quick:.1f} s |",
            f"| **warm, whole command** | **{wall:.1f} s** |",
            f"| CPU of the warm command and its workers | {cpu:.1f} s ({cpu / wall:.2f} cores busy on average) |"]
    for name, seconds in timing["phases_s"].items():
        out.append(f"| phase: {name} | {seconds:.1f} s |")
    out.append(f"| of which figures drawn in the main process while the runs go | {timing['figures_s']:.1f} s |")
    for section in report.get("sections", []):
        cpu_s = section.get("cpu_time_s")
        cpu_text = f" (CPU {cpu_s:.1f} s)" if isinstance(cpu_s, (int, float)) else ""
        out.append(f"| section `{section['provider']}` (wall in its process) | {section['wall_time_s']:.1f} s{cpu_text} |")
    for name, seconds in regimes.get("timing", {}).get("phases_s", {}).items():
        out.append(f"| regimes section: {name} | {seconds:.1f} s |")
    out += ["", f"Targets: warm ≤ {TARGET_S:g} s **{_verdict(wall, TARGET_S)}**; cold ≤ {COLD_TARGET_S:g} s "
            f"**{_verdict(cold, COLD_TARGET_S)}**. The sections run while the others do: the phase "
            "\"report sections\" is the wall of all of them together; with two cores the warm command cannot take "
            f"less than its CPU time / 2 = {cpu / 2:.1f} s.", "",
            f"Load average when the run ended: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) "
            f"on {os.cpu_count()} cores; the command's own processes account for at most 3.", ""]
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(run())
