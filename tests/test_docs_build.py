"""The documentation site builds with warnings as errors (``mkdocs build --strict``).

Skipped, with the reason shown, where mkdocs or mkdocstrings is not installed
(they are in the ``test`` and ``docs`` extras, so CI runs this).
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _require(module: str) -> None:
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed: pip install '.[docs]' to build the docs")


@pytest.mark.integration  # builds the whole site in a subprocess
def test_mkdocs_build_strict(tmp_path):
    for module in ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python"):
        _require(module)
    site = tmp_path / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # the pages exist and the API pages were generated from the docstrings
    for page in ("index.html", "nomenclature.html", "examples.html", "errata.html", "reports.html", "lmstage.html", "dualstage.html"):
        assert (site / page).is_file(), page
    api = {p.name: p.read_text(encoding="utf-8") for p in (site / "api").glob("*.html")}
    assert {"lmstage.html", "dualstage.html", "control.html", "report.html"} <= set(api)
    assert 'id="stagelab.report.write_report"' in api["report.html"]
    assert 'id="stagelab.lmstage.load"' in api["lmstage.html"]
    for name, text in api.items():
        assert len(re.findall(r'id="stagelab\.[\w.]+"', text)) >= 5, f"{name} documents almost nothing"
    nomenclature = (site / "nomenclature.html").read_text(encoding="utf-8")
    for symbol in ("FO", "CM", "CS", "PA", "k_n", "c_n", "mu", "J_xx", "d1", "k1", "k2, k3", "m_p", "a", "B"):
        assert f"<td>{symbol}" in nomenclature, symbol


def test_mkdocs_hook_demotes_only_unit_brackets():
    import logging

    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import mkdocs_hooks
    finally:
        sys.path.pop(0)
    f = mkdocs_hooks._UnitBrackets()

    def level(msg: str) -> int:
        record = logging.LogRecord("x", logging.WARNING, __file__, 1, msg, None, None)
        f.filter(record)
        return record.levelno

    assert level("api/x.md: Could not find cross-reference target 'm, m, rad'") == logging.INFO
    assert level("api/x.md: Could not find cross-reference target 'kg'") == logging.INFO
    assert level("api/x.md: Could not find cross-reference target 'stagelab.nope.thing'") == logging.WARNING
    assert level("something else entirely") == logging.WARNING


def test_every_example_is_listed_on_the_examples_page():
    page = (ROOT / "docs" / "examples.md").read_text(encoding="utf-8")
    scripts = sorted(p.name for p in (ROOT / "docs" / "examples").glob("*.py"))
    assert scripts
    for name in scripts:
        assert f"(examples/{name})" in page, f"docs/examples.md does not list {name}"
