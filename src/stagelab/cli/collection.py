"""Python's cyclic garbage collector during one run of the ``stagelab`` command (:func:`stagelab.cli.main`).

Starting a command imports what it uses: a few hundred thousand objects
(modules, classes, numba's typing tables) that all live until the process
ends, and next to no garbage. Each collection their allocations trigger
traverses them all the same, about a tenth of a second of a warm
``stagelab dualstage simulate``; and when the process ends, the interpreter's
finalisation traverses the whole heap again, several times, a further 0.2 s.
So, for the run of the console script (and ``python -m stagelab``):

- :func:`pause`: no collection while the command line starts (imports, parsing);
- :func:`resume`, as a command's own work begins: the objects made so far go
  to the collector's permanent generation (:func:`gc.freeze`) and collection
  resumes, so the command's garbage is collected as usual and the start-up
  objects are not traversed again;
- :func:`finish`, as the run ends: the objects left are frozen too, so the
  finalisation no longer traverses them. ``atexit`` handlers and
  ``weakref.finalize`` callbacks run as before; what goes unexamined is
  garbage still in reference cycles when the process exits (its memory goes
  with the process).

Importing :mod:`stagelab.cli` changes nothing: only :func:`stagelab.cli.main` pauses.
"""

from __future__ import annotations

import gc

__all__ = ["pause", "resume", "finish"]

_paused = False


def pause() -> None:
    """Stop collecting until :func:`resume` (if the collector is on)."""
    global _paused
    if gc.isenabled():
        gc.disable()
        _paused = True


def resume() -> None:
    """Freeze what exists and collect again, if :func:`pause` stopped the collector (else nothing)."""
    global _paused
    if _paused:
        _paused = False
        gc.freeze()
        gc.enable()


def finish() -> None:
    """The run is over: freeze what is left (the interpreter's finalisation skips it) and collect as before."""
    resume()
    gc.freeze()
