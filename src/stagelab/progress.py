"""Progress of long work, shown on a terminal's stderr: one mechanism for every command.

A command wraps its long call in :func:`task`; the code doing the work calls
:func:`tick` as it goes (an optimiser evaluation, a finished chunk or
section) without knowing whether anyone is watching::

    with progress.task("design", total=n_combinations):
        for combo in combinations:
            ...
            progress.tick()

The bar (rich) appears only once the work has lasted ``delay`` seconds, is
drawn on stderr, never on stdout (``--json -`` and redirected tables stay
clean), only when stderr is a terminal, and not at all after
:func:`set_quiet` (the commands' ``--quiet``). It disappears when the work
ends.
"""

from __future__ import annotations

import contextlib
import sys
import time
from typing import Iterator

__all__ = ["Bar", "task", "tick", "set_quiet", "shown"]

_STATE = {"quiet": False}
_CURRENT: list[tuple[str, "Bar"]] = []


def set_quiet(quiet: bool) -> None:
    """Switch every progress bar off (``quiet=True``) or back on."""
    _STATE["quiet"] = bool(quiet)


def shown() -> bool:
    """Whether a bar would be drawn: stderr is a terminal and progress is not switched off."""
    stream = sys.stderr
    return not _STATE["quiet"] and bool(getattr(stream, "isatty", lambda: False)())


class Bar:
    """A progress bar that appears once its work has lasted ``delay`` seconds (see the module docstring).

    Parameters
    ----------
    total : int or None
        Steps of the work; None when not known (the bar counts the steps done).
    description : str
        Shown before the bar.
    enabled : bool
        False: never drawn (the caller's own ``--no-progress``).
    delay : float
        Seconds of work before the bar appears [s]; 0 shows it at once
        (work that reports no steps: a spinner with the elapsed time).
    label : str
        Name of the steps counted when ``total`` is None (``"evaluations"``).
    """

    def __init__(self, total: int | None, description: str, enabled: bool = True, delay: float = 1.0,
                 label: str = "") -> None:
        self.total, self.description, self.delay, self.label = total, description, delay, label
        self.enabled = enabled and shown()
        self.start = time.perf_counter()
        self.done = 0
        self._bar = None
        self._task = None
        if self.enabled and delay <= 0:  # work without steps: a spinner from the start
            self._open()

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more steps done; draw the bar once the work has lasted ``delay``."""
        self.done += n
        if not self.enabled:
            return
        unfinished = self.total is None or self.done < self.total
        if self._bar is None and unfinished and time.perf_counter() - self.start > self.delay:
            self._open()
        elif self._bar is not None:
            self._bar.update(self._task, completed=self.done)

    def _open(self) -> None:
        from rich.console import Console  # rich's live display only once a bar is drawn
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        count = MofNCompleteColumn() if self.total is not None else TextColumn(
            f"{{task.completed}} {self.label}" if self.label else "")
        rest = TimeRemainingColumn() if self.total is not None else TimeElapsedColumn()
        self._bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), count, rest,
                             console=Console(stderr=True), transient=True)
        self._bar.start()
        self._task = self._bar.add_task(self.description, total=self.total, completed=self.done)

    def close(self) -> None:
        """Remove the bar (if it was drawn)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


@contextlib.contextmanager
def task(description: str, total: int | None = None, enabled: bool = True, delay: float = 1.0,
         counts: str = "step") -> Iterator[Bar]:
    """A :class:`Bar` that :func:`tick` advances while the block runs.

    ``counts`` names the steps it counts (``"evaluation"`` of an optimiser,
    ``"combination"`` of a design, ``"step"``); a tick advances the innermost
    running task that counts its kind, so an inner engine's ticks do not
    advance an outer bar of other steps.
    """
    bar = Bar(total, description, enabled, delay, label="" if counts == "step" else f"{counts}s")
    _CURRENT.append((counts, bar))
    try:
        yield bar
    finally:
        _CURRENT.remove((counts, bar))
        bar.close()


def tick(n: int = 1, kind: str = "step") -> None:
    """Count ``n`` steps of ``kind`` in the innermost :func:`task` counting them (nothing when none runs)."""
    for counts, bar in reversed(_CURRENT):
        if counts == kind:
            bar.advance(n)
            return
