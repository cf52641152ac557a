"""Progress bars: on a terminal's stderr only, off with --quiet, never on stdout."""

from __future__ import annotations

import io
import sys

import pytest
from typer.testing import CliRunner

from stagelab import progress
from stagelab.cli import app


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def terminal(monkeypatch):
    """A terminal as stderr (set in the test body: pytest's capture replaces sys.stderr after the fixtures)."""
    err = _Terminal()
    progress.set_quiet(False)
    yield lambda: monkeypatch.setattr(sys, "stderr", err) or err
    progress.set_quiet(False)


def test_bar_is_drawn_on_a_terminal_stderr_and_not_on_stdout(terminal, monkeypatch):
    terminal = terminal()
    out = _Terminal()
    monkeypatch.setattr(sys, "stdout", out)
    with progress.task("work", total=3, delay=0) as bar:
        for _ in range(3):
            progress.tick()
    assert bar.done == 3 and bar.enabled
    assert "work" in terminal.getvalue()
    assert out.getvalue() == ""


def test_quiet_or_no_terminal_draws_nothing(terminal, monkeypatch):
    terminal = terminal()
    progress.set_quiet(True)
    with progress.task("work", total=2, delay=0) as bar:
        progress.tick(2)
    assert not bar.enabled and bar.done == 2 and terminal.getvalue() == ""
    progress.set_quiet(False)
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # a pipe or a file
    assert not progress.shown() and not progress.Bar(2, "work", delay=0).enabled


def test_a_tick_advances_the_innermost_task_counting_its_kind():
    with progress.task("outer", total=2) as outer:
        with progress.task("fit", counts="evaluation") as fit:
            progress.tick(kind="evaluation")
            progress.tick(kind="evaluation")
            progress.tick()
        progress.tick(kind="combination")  # no task counts it: ignored
    assert (outer.done, fit.done) == (1, 2)
    progress.tick()  # no task at all: nothing happens


@pytest.mark.parametrize("command", [["design", "no-such-stage"], ["repeatability", "no-such-stage"],
                                     ["sweep", "no-such-stage", "--grid", "cm=0", "--out", "x.nc"],
                                     ["dualstage", "identify", "no-such-file.csv"], ["reproduce", "no-such-paper"]])
def test_long_commands_take_quiet(command):
    result = CliRunner().invoke(app, [*command, "--quiet"])
    assert result.exit_code == 2 and "No such option" not in result.output
    progress.set_quiet(False)
