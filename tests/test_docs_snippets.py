"""The Python snippets of the docs pages run as written.

Every fenced ``python`` block of the pages below is executed in a fresh
interpreter in a temporary directory (``MPLBACKEND=Agg``). The reports page
runs a whole reproduction, so it is marked slow.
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
PAGES = {"index.md": False, "reports.md": True}  # page -> slow


def _blocks(page: str) -> list[str]:
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, re.S)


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
