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


def _integration() -> dict:
    spec = importlib.util.spec_from_file_location("stagelab_tests_conftest", ROOT / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.INTEGRATION


INTEGRATION = _integration()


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
