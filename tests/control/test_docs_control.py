"""The Python snippets of docs/control.md run as written and print what the page says."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Runs each snippet (JSON list on stdin) in a namespace of its own, in one interpreter
#: (imported once), and writes what each printed as a JSON list.
_RUNNER = """
import contextlib, io, json, sys
printed = []
for i, code in enumerate(json.load(sys.stdin)):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, f"docs/control.md, snippet {i + 1}", "exec"), {"__name__": "__main__"})
    printed.append(buf.getvalue())
json.dump(printed, sys.stdout)
"""


def test_control_page_snippets_run_and_print_the_commented_values(tmp_path):
    text = (ROOT / "docs" / "control.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 2
    proc = subprocess.run([sys.executable, "-c", _RUNNER], input=json.dumps(blocks), cwd=tmp_path,
                          env=dict(os.environ, MPLBACKEND="Agg"), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    printed = json.loads(proc.stdout)
    assert len(printed) == len(blocks)
    for code, stdout in zip(blocks, printed):
        # every `print(...)  # value` line prints that value
        expected = [m.group(1).strip() for m in re.finditer(r"^print\(.*\)\s+# (.*)$", code, re.M)]
        assert stdout.split("\n")[: len(expected)] == expected
