"""The Python snippets of docs/control.md run as written and print what the page says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_control_page_snippets_run_and_print_the_commented_values(tmp_path):
    text = (ROOT / "docs" / "control.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 2
    for code in blocks:
        proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=dict(os.environ, MPLBACKEND="Agg"),
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        # every `print(...)  # value` line prints that value
        expected = [m.group(1).strip() for m in re.finditer(r"^print\(.*\)\s+# (.*)$", code, re.M)]
        assert proc.stdout.split("\n")[: len(expected)] == expected
