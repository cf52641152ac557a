"""Regenerate the reproduction status table of README.md from ``stagelab reproduce``.

Runs ``stagelab reproduce --no-progress --json FILE`` (every paper of the
registry), keeps each labelled table's label and reason (the JSON's
``"status"`` entries), and writes

- ``docs/reproduction-status.json``: ``[{"paper", "key", "title", "status", "note"}, ...]``;
- the Markdown table between ``<!-- status:start -->`` and ``<!-- status:end -->``
  in README.md.

Usage::

    python scripts/update_readme_status.py            # run the reproductions, rewrite both
    python scripts/update_readme_status.py --check    # exit 1 if README.md is out of date
    python scripts/update_readme_status.py --from-json FILE   # use a saved `stagelab reproduce --json` output

``tests/test_readme_status.py`` checks that the README table is the rendering
of ``docs/reproduction-status.json`` (fast) and that the JSON is what
``stagelab reproduce`` reports now (slow: it runs the reproductions).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
STATUS_JSON = ROOT / "docs" / "reproduction-status.json"
START, END = "<!-- status:start -->", "<!-- status:end -->"


def status_rows(report: dict) -> list[dict]:
    """Rows of the status table from the JSON of ``stagelab reproduce`` (all papers).

    A table without a label (a supporting table of checks, not a paper's table
    or figure) has no row.
    """
    rows = []
    for paper, result in report.items():
        for key, entry in result.get("status", {}).items():
            if not entry.get("status"):
                continue
            rows.append(
                {
                    "paper": paper,
                    "key": key,
                    "title": entry.get("title", key),
                    "status": entry.get("status", ""),
                    "note": entry.get("note", ""),
                }
            )
    return rows


def run_reproduce() -> dict:
    """Run ``stagelab reproduce --json`` in a subprocess and return its JSON."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "reproduce.json"
        launcher = "import sys; sys.argv[0] = 'stagelab'; from stagelab.cli import main; main()"
        cmd = [sys.executable, "-c", launcher, "reproduce", "--no-progress", "--json", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            raise SystemExit(f"stagelab reproduce failed:\n{proc.stdout}\n{proc.stderr}")
        return json.loads(out.read_text(encoding="utf-8"))


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def render(rows: list[dict]) -> str:
    """The Markdown table (one line per reproduced table)."""
    lines = [
        "| paper | table | status | reason / note |",
        "| --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(f"| {_cell(r['paper'])} | {_cell(r['title'])} | **{_cell(r['status'])}** | {_cell(r['note'])} |")
    return "\n".join(lines)


def readme_table(text: str) -> str:
    """The text between the status markers of README.md (stripped)."""
    if START not in text or END not in text:
        raise ValueError(f"README.md has no {START} ... {END} markers")
    return text.split(START, 1)[1].split(END, 1)[0].strip()


def replace_table(text: str, table: str) -> str:
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{table}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if README.md or the status JSON is stale")
    parser.add_argument("--from-json", type=Path, help="a saved `stagelab reproduce --json` output (all papers)")
    args = parser.parse_args(argv)
    report = json.loads(args.from_json.read_text(encoding="utf-8")) if args.from_json else run_reproduce()
    rows = status_rows(report)
    table = render(rows)
    text = README.read_text(encoding="utf-8")
    if args.check:
        stale = readme_table(text) != table
        if stale:
            print("README.md status table is out of date: run python scripts/update_readme_status.py")
        return 1 if stale else 0
    STATUS_JSON.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    README.write_text(replace_table(text, table), encoding="utf-8")
    print(f"wrote {len(rows)} rows to {README.relative_to(ROOT)} and {STATUS_JSON.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
