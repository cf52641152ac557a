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


@pytest.fixture
def kernel_cache_kept_while_unchanged():
    """``check(drop, folder, cached, other)``: ``drop(folder)`` (a kernel's stale-cache check) deletes the kernel's
    cache file ``cached`` in ``folder/__pycache__`` while no stamp is there, never another module's ``other``,
    and keeps the file written again while its inputs are unchanged; returns the cache file's path."""

    def check(drop, folder, cached: str, other: str):
        cache = folder / "__pycache__"
        cache.mkdir()
        cached, other = cache / cached, cache / other
        cached.write_text("x")
        other.write_text("x")
        assert drop(folder) and not cached.exists() and other.exists()  # no stamp yet
        cached.write_text("x")
        assert not drop(folder) and cached.exists()  # unchanged model: cache kept
        return cached

    return check
