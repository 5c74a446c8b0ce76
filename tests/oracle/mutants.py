"""The issue-8 mutation check, by hand: ``python tests/oracle/mutants.py`` from the repository root.

Applies each mutant of issue 8 item 1 to the shipped source, runs the oracle and golden tests,
prints which tests failed, and puts the file back exactly as it was (from memory, in a
``finally``; uncommitted edits survive). Every mutant must make at least one test fail; the
script exits 1 if one does not, or if a mutant's target text is no longer found (then update the
edit below to the new code, keeping its meaning).
"""

import re
import subprocess
import sys
from pathlib import Path

P, K, R = Path("src/fosmc/controllers/proposed.py"), Path("src/fosmc/kernels/controllers.py"), Path("src/fosmc/kernels/rbf.py")
MUTANTS = {
    "Ĥᵀξ dropped from (3.10)": [(K, "        u[0] += hh[0]\n        u[1] += hh[1]\n", "        pass  # MUTANT\n")],
    "(4.1) sign reversed": [(R, "H[i, k] = H[i, k] * decay + g * r[k]", "H[i, k] = H[i, k] * decay - g * r[k]")],
    "Qχ̄ dropped from Δ": [(K, "        u[k] += g[F_Q + k] * e[k]\n", "        pass  # MUTANT\n")],
    "r/(2π) for r/(2π²)": [(P, "self._inv_2pi2 = 1.0 / (2.0 * pi**2)", "self._inv_2pi2 = 1.0 / (2.0 * pi)")],
    # χ̄ and χ̄̇ live in z[0:2] and z[2:4], the network input's first entries: swapping the slots swaps the input
    "χ̄ and χ̄̇ swapped in the network input": [(K, "    e = z[0:2]\n    e_dot = z[2:4]\n", "    e = z[2:4]\n    e_dot = z[0:2]\n")],
    "fractional order + 0.1": [(P, "                self.alpha + 1.0,", "                self.alpha + 1.1,")],
}


def main() -> int:
    survivors = []
    for name, edits in MUTANTS.items():
        originals = {path: path.read_text(encoding="utf-8") for path, _, _ in edits}
        try:
            for path, old, new in edits:
                text = path.read_text(encoding="utf-8")
                if text.count(old) != 1:
                    print(f"{name}: target text not found once in {path}: {old!r}")
                    return 1
                path.write_text(text.replace(old, new), encoding="utf-8")
            out = subprocess.run([sys.executable, "-m", "pytest", "-W", "error", "-q", "-p", "no:cacheprovider",
                                  "tests/oracle", "tests/test_golden.py"], capture_output=True, text=True).stdout
        finally:
            for path, text in originals.items():
                path.write_text(text, encoding="utf-8")
        failed = re.findall(r"^FAILED (\S+)", out, re.M)
        print(f"{name}: {len(failed)} failed")
        for test in failed:
            print(f"    {test}")
        if not failed:
            survivors.append(name)
    if survivors:
        print(f"SURVIVED: {', '.join(survivors)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
