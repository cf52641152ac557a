"""The README's reproduction status table is what ``stagelab reproduce`` reports.

``scripts/update_readme_status.py`` runs ``stagelab reproduce --json``, stores
the label and reason of every table in ``docs/reproduction-status.json`` and
renders them between the ``<!-- status:start/end -->`` markers of README.md.

- fast: the README table is exactly the rendering of the stored status, and the
  stored status covers every paper of the registry with valid labels;
- slow (``pytest -m slow``; it runs every reproduction, tens of seconds to
  minutes): the stored status is what ``stagelab reproduce`` reports now.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from stagelab.reproduce import REGISTRY
from stagelab.results import Status

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("update_readme_status", ROOT / "scripts" / "update_readme_status.py")
update = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(update)


def _stored() -> list[dict]:
    return json.loads(update.STATUS_JSON.read_text(encoding="utf-8"))


def test_readme_table_renders_the_stored_status():
    rows = _stored()
    table = update.readme_table(update.README.read_text(encoding="utf-8"))
    assert table == update.render(rows)
    assert {r["paper"] for r in rows} == set(REGISTRY)
    labels = {s.value for s in Status}
    assert all(r["status"] in labels for r in rows), [r["status"] for r in rows]
    assert len(table.splitlines()) == len(rows) + 2


def test_render_and_replace():
    rows = [{"paper": "p", "key": "t1", "title": "Table 1 | a", "status": "not reproducible", "note": "because\nof x"}]
    table = update.render(rows)
    assert table.splitlines()[-1] == "| p | Table 1 \\| a | **not reproducible** | because of x |"
    text = f"intro\n{update.START}\nold\n{update.END}\nrest\n"
    new = update.replace_table(text, table)
    assert update.readme_table(new) == table and new.startswith("intro\n") and new.endswith("\nrest\n")
    report = {"p": {"t1": [], "status": {"t1": {"status": "reproduced", "note": "n", "title": "T"},
                                        "fit": {"status": "", "note": "supporting table", "title": "F"}}}}
    assert update.status_rows(report) == [{"paper": "p", "key": "t1", "title": "T", "status": "reproduced", "note": "n"}]


@pytest.mark.slow
def test_stored_status_is_what_stagelab_reproduce_reports():
    rows = update.status_rows(update.run_reproduce())
    assert rows == _stored(), "README status is stale: run python scripts/update_readme_status.py"
