"""Run benchmark modules and optionally record their results in BENCHMARKS.md.

Usage::

    python benchmarks/run.py [names...] [--write] [--blas-threads N]

Every ``benchmarks/bench_<name>.py`` module defines ``run() -> str`` returning one markdown
section (without a top-level heading line of its own is fine). ``names`` selects modules by
``<name>`` (default: all). The sections are printed; with ``--write`` each one replaces its
own block between ``<!-- bench:<name> -->`` and ``<!-- /bench:<name> -->`` in BENCHMARKS.md
at the repository root (appended if absent); other blocks are left alone. Each block starts
with the exact command, the date and the machine it was measured on.

``--blas-threads N`` sets ``OPENBLAS_NUM_THREADS``/``OMP_NUM_THREADS``/``MKL_NUM_THREADS``
before numpy is imported. On a loaded 2-core machine multi-threaded OpenBLAS stalls for
milliseconds in calls that take microseconds single-threaded, so ``1`` gives steadier numbers.

Benchmarks are never part of the test suite: timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import os
import platform
import re
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH_DIR = ROOT / "benchmarks"
OUTPUT = ROOT / "BENCHMARKS.md"
PREAMBLE = (
    "# Benchmarks\n\n"
    "Measured numbers, one section per `benchmarks/bench_*.py` module. Regenerate a section "
    "with `python benchmarks/run.py NAME --write` (all sections: no NAME). Timings come from "
    "a shared machine and are noisy; compare ratios within one section rather than "
    "absolute numbers across sections.\n"
)


def discover() -> list[str]:
    """Names of all benchmark modules (``bench_<name>.py`` -> ``<name>``)."""
    return sorted(p.stem[len("bench_"):] for p in BENCH_DIR.glob("bench_*.py"))


def load(name: str):
    path = BENCH_DIR / f"bench_{name}.py"
    if not path.exists():
        raise SystemExit(f"no benchmark module {path.relative_to(ROOT)} (known: {', '.join(discover())})")
    spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not callable(getattr(module, "run", None)):
        raise SystemExit(f"{path.relative_to(ROOT)} defines no run() -> str")
    return module


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> str:
    import numpy
    import scipy

    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    return (
        f"{platform.platform()}, Python {platform.python_version()}, CPU {cpu_model()}, "
        f"{os.cpu_count()} cores, numpy {numpy.__version__}, scipy {scipy.__version__}, "
        f"BLAS threads {threads}"
    )


def block(name: str, body: str, command: str, seconds: float) -> str:
    date = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    meta = (
        f"_Command:_ `{command}`  \n_Date:_ {date} (run took {seconds:.0f} s)  \n"
        f"_Machine:_ {machine()}"
    )
    return f"<!-- bench:{name} -->\n{meta}\n\n{body.strip()}\n<!-- /bench:{name} -->"


def write(sections: dict[str, str]) -> None:
    text = OUTPUT.read_text() if OUTPUT.exists() else PREAMBLE
    for name, content in sections.items():
        pattern = re.compile(
            rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->", re.DOTALL
        )
        if pattern.search(text):
            text = pattern.sub(lambda _m, c=content: c, text)
        else:
            text = text.rstrip("\n") + "\n\n" + content + "\n"
    OUTPUT.write_text(text if text.endswith("\n") else text + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help=f"benchmarks to run (default all: {' '.join(discover())})")
    parser.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    parser.add_argument("--blas-threads", type=int, metavar="N", help="BLAS/OpenMP threads")
    args = parser.parse_args(argv)
    if args.blas_threads is not None:
        if "numpy" in sys.modules:
            raise SystemExit("--blas-threads must be applied before numpy is imported")
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
    names = args.names or discover()
    command = "python benchmarks/run.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    sections = {}
    for name in names:
        module = load(name)
        start = time.perf_counter()
        body = module.run()
        sections[name] = block(name, body, command.strip(), time.perf_counter() - start)
        print(sections[name], flush=True)
        print()
    if args.write:
        write(sections)
        print(f"updated {OUTPUT.relative_to(ROOT)}: {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
