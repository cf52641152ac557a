"""The list of integration tests in ``tests/conftest.py`` names tests that exist.

A test file that moves or a test that is renamed would otherwise silently
fall into the fast tier.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _conftest():
    spec = importlib.util.spec_from_file_location("stagelab_tests_conftest", ROOT / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CONFTEST = _conftest()
INTEGRATION = CONFTEST.INTEGRATION


@pytest.mark.parametrize("path", sorted(INTEGRATION))
def test_integration_list_names_existing_tests(path):
    file = ROOT / path
    assert file.is_file(), f"tests/conftest.py lists {path}, which does not exist"
    names = INTEGRATION[path]
    if names == "*":
        return
    text = file.read_text(encoding="utf-8")
    missing = [n for n in names if not re.search(rf"^def {re.escape(n)}\(", text, re.M)]
    assert not missing, f"tests/conftest.py lists {missing} in {path}, which has no such test"


def test_whole_files_and_names_are_not_mixed():
    for path, names in INTEGRATION.items():
        assert names == "*" or (isinstance(names, tuple) and names and all(isinstance(n, str) for n in names)), path


@pytest.mark.parametrize(
    "markexpr, selects",
    [
        ("", True),
        ("not slow", True),
        ("slow", True),
        ("integration", True),
        ("slow or not integration", True),
        ("not slow and not integration", False),
        ("not integration", False),
        ("not (slow or integration)", False),
    ],
)
def test_whole_integration_files_are_left_uncollected_only_when_deselected(markexpr, selects):
    assert CONFTEST._may_select_integration(markexpr) is selects


def test_ci_runs_the_readme_test_command_and_the_test_extra_has_its_plugin():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    command = re.search(r"^pip install '\.\[test\]' && ((?:python -m )?pytest[^\n]*)$", readme, re.M).group(1)
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert command in ci, f".ci/run does not run the README's test command {command!r}"
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    extra = re.search(r"^test = \[(.*?)\]$", pyproject, re.M | re.S).group(1)
    assert ("-n " not in command) or "pytest-xdist" in extra  # -n is pytest-xdist's option
