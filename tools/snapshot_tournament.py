"""Copy a finished `fosmc tournament` folder's section, tables and figures into docs/report/tournament/.

    python tools/snapshot_tournament.py results/tournament

The docs page docs/tournament.md links the snapshot; tests/test_tournament.py checks that its
text agrees with the tables copied beside it (the numbers are the run's, not retyped).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "docs" / "report" / "tournament"
FILES = ("tournament.md", "leaderboard.csv", "rankings.csv", "matched.csv", "paired.csv", "tournament.json")
PATTERNS = ("pareto_*.png", "tuning_*.png", "tuned_gains_*.toml")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__)
        return 2
    source = Path(argv[0])
    missing = [name for name in FILES if not (source / name).is_file()]
    if missing:
        print(f"{source} is not a finished tournament folder (missing {', '.join(missing)})")
        return 2
    if TARGET.exists():
        shutil.rmtree(TARGET)
    TARGET.mkdir(parents=True)
    for name in FILES:
        shutil.copyfile(source / name, TARGET / name)
    for pattern in PATTERNS:
        for path in sorted(source.glob(pattern)):
            shutil.copyfile(path, TARGET / path.name)
    text = (TARGET / "tournament.md").read_text(encoding="utf-8")
    (TARGET / "tournament.md").write_text(text.replace("## Against the standard methods",
                                                       "# Against the standard methods (snapshot)", 1),
                                          encoding="utf-8")
    print(f"wrote {TARGET.relative_to(ROOT)}/")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
