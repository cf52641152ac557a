"""Fixtures shared by the dual-stage tests."""

import pytest

from stagelab.dualstage import load
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.loops import analyze_loops
from stagelab.dualstage.control.spec import read_controller


@pytest.fixture(scope="module")
def stage():
    """The bundled [Pechgraber2025] stage."""
    return load("pechgraber2025")


@pytest.fixture(scope="session")
def table1_control():
    """Table 1's controller (the bundled stage's ``[controller]``) applied to the bundled stage."""
    return build_control("pechgraber2025", read_controller("pechgraber2025"))


@pytest.fixture(scope="session")
def table1_loops(table1_control):
    """``table1_loops(**options)`` is ``analyze_loops(table1_control, **options)``, computed once per run for each set of options."""
    done = {}

    def loops(**options):
        key = tuple(sorted(options.items()))
        if key not in done:
            done[key] = analyze_loops(table1_control, **options)
        return done[key]

    return loops
