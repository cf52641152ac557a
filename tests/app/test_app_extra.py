"""The ``app`` extra installs every package the web app imports, and the ``test`` extra installs the app's."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower() for r in requirements}


def _imported(folder: Path) -> set[str]:
    """Top-level names of the modules imported anywhere under ``folder`` (absolute imports)."""
    names: set[str] = set()
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def test_app_extra_lists_every_package_the_app_imports_and_the_test_extra_holds_them():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    base = _names(project["dependencies"])
    app = _names(project["optional-dependencies"]["app"])
    test = _names(project["optional-dependencies"]["test"])
    third_party = {m for m in _imported(ROOT / "src" / "stagelab" / "app")
                   if m not in sys.stdlib_module_names and m != "stagelab"}
    assert {"panel", "bokeh"} <= third_party
    assert third_party <= base | app, f"imported by the app but in no requirement: {sorted(third_party - base - app)}"
    assert app <= test, f"in the app extra but not in the test extra: {sorted(app - test)}"
