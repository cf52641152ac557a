"""The Python snippets of the docs pages run as written.

Every fenced ``python`` block of the pages below is executed in a fresh
interpreter in a temporary directory (``MPLBACKEND=Agg``). The reports page
runs a whole reproduction, so it is marked slow; the robustness page's Monte
Carlo runs on 2 plants instead of the 200 it shows (the one text changed).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration  # each snippet runs in a fresh interpreter

ROOT = Path(__file__).resolve().parent.parent
PAGES = {"index.md": False, "reports.md": True, "dualstage.md": False, "robustness.md": False}  # page -> slow

#: page -> (text as written, text run): a smaller case of the same call
TINY = {"robustness.md": ("samples=200", "samples=2")}


def _blocks(page: str) -> list[str]:
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    if page in TINY:
        shown, run = TINY[page]
        assert any(shown in b for b in blocks), f"docs/{page} no longer has {shown!r}"
        blocks = [b.replace(shown, run) for b in blocks]
    return blocks


@pytest.mark.parametrize(
    "page", [pytest.param(p, marks=pytest.mark.slow) if slow else p for p, slow in PAGES.items()]
)
def test_python_snippets_run(page, tmp_path):
    blocks = _blocks(page)
    assert blocks, f"docs/{page} has no python snippet"
    for code in blocks:
        proc = subprocess.run(
            [sys.executable, "-c", code],
            cwd=tmp_path,
            env=dict(os.environ, MPLBACKEND="Agg"),
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, f"docs/{page} snippet failed:\n{code}\n{proc.stderr}"
