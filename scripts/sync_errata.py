"""Copy ``docs/errata.md`` into the package as ``stagelab/report/templates/errata.md``.

``docs/`` is not installed with the package, so HTML reports made by an installed
stagelab (outside a source tree) read the errata from this bundled snapshot
(see :func:`stagelab.report.load_errata`). Run this after editing the errata::

    python scripts/sync_errata.py          # write the snapshot
    python scripts/sync_errata.py --check  # exit 1 if the snapshot is stale
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "docs" / "errata.md"
SNAPSHOT = ROOT / "src" / "stagelab" / "report" / "templates" / "errata.md"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report whether the snapshot is current")
    args = parser.parse_args(argv)
    text = SOURCE.read_text(encoding="utf-8")
    current = SNAPSHOT.read_text(encoding="utf-8") if SNAPSHOT.exists() else None
    if args.check:
        if current != text:
            print(f"{SNAPSHOT.relative_to(ROOT)} differs from {SOURCE.relative_to(ROOT)}; run python scripts/sync_errata.py")
            return 1
        print("errata snapshot is current")
        return 0
    SNAPSHOT.write_text(text, encoding="utf-8")
    print(f"wrote {SNAPSHOT.relative_to(ROOT)} ({len(text)} characters)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
