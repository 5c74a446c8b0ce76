"""Benchmark of ``fosmc reproduce`` end to end, warm, with its phase breakdown (issue 9).

The command is run as the user runs it — ``fosmc reproduce --out DIR`` in a fresh process,
2 workers (the default), single-threaded BLAS — after a ``--quick`` run in another process
has made sure the compiled kernels are in the on-disk cache ("warm"). Reported: the wall
time measured around the process, the CPU time of the process and its workers, the phases
the command records in ``report.json`` (``timing``), each report section's wall time and the
regimes section's own split (maps per scenario, Monte Carlo claims), against the issue's
target of 8 s. Measured once (a run takes about a minute). ``run()`` returns a markdown
section; see ``benchmarks/run.py``.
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

TARGET_S = 8.0


def _fosmc(*args: str) -> tuple[float, float]:
    """Run ``fosmc ARGS`` in a new process; (wall, CPU of it and its children) in s."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from fosmc.cli import app; app()", *args], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run() -> str:
    with tempfile.TemporaryDirectory() as tmp:
        _fosmc("reproduce", "--quick", "--quiet", "--out", str(Path(tmp) / "quick"))  # the kernels are cached
        shutil.rmtree(Path(tmp) / "quick")
        wall, cpu = _fosmc("reproduce", "--quiet", "--out", str(Path(tmp) / "full"))
        report = json.loads((Path(tmp) / "full" / "report.json").read_text())
        regimes_path = Path(tmp) / "full" / "regimes.json"
        regimes = json.loads(regimes_path.read_text()) if regimes_path.is_file() else {}
    timing = report["timing"]
    load = os.getloadavg()
    out = ["## reproduce — `fosmc reproduce` end to end, warm", ""]
    out += ["`fosmc reproduce --out DIR` (paper scenario, full horizon, 2 workers, with the animation and every "
            "report section) in a new process, after a `--quick` run has cached the compiled kernels.", ""]
    verdict = "met" if wall <= TARGET_S else f"missed by {wall - TARGET_S:.1f} s ({wall / TARGET_S:.1f}× the target)"
    out += ["| what | time |", "|---|---|",
            f"| **wall, whole command** | **{wall:.1f} s** |",
            f"| CPU of the command and its workers | {cpu:.1f} s ({cpu / wall:.2f} cores busy on average) |"]
    for name, seconds in timing["phases_s"].items():
        out.append(f"| phase: {name} | {seconds:.1f} s |")
    out.append(f"| of which figures drawn in the main process while the runs go | {timing['figures_s']:.1f} s |")
    for section in report.get("sections", []):
        out.append(f"| section `{section['provider']}` (wall in its process) | {section['wall_time_s']:.1f} s |")
    for name, seconds in regimes.get("timing", {}).get("phases_s", {}).items():
        out.append(f"| regimes section: {name} | {seconds:.1f} s |")
    out += ["", f"Target ≤ {TARGET_S:g} s warm: **{verdict}**. The sections run while the others do: the phase "
            "\"report sections\" is the wall of all of them together.", "",
            f"Load average when the run ended: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) "
            f"on {os.cpu_count()} cores; the command's own processes account for at most 3.", ""]
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(run())
