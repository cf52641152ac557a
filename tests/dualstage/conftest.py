"""Fixtures shared by the dual-stage tests."""

import pytest

from stagelab.dualstage import load


@pytest.fixture(scope="module")
def stage():
    """The bundled [Pechgraber2025] stage."""
    return load("pechgraber2025")
