"""stagelab: model, simulate, design and control precision linear stages.

Two systems are its first citizens:

- :mod:`stagelab.lmstage` -- the offset-driven platform on LM guides of [Cho2022]
  (yaw dynamics, design studies, balancing weight, repeatability);
- :mod:`stagelab.dualstage` -- the 3-DoF dual-stage metrology positioner of
  [Pechgraber2025] (Euler-Lagrange model, friction regimes, identification,
  modal decoupling, PID + notch control at 10 kHz, measurement error).

The shared parts live beside them: :mod:`stagelab.units`, :mod:`stagelab.config`,
:mod:`stagelab.physics.guides`, :mod:`stagelab.physics.profiles`, :mod:`stagelab.physics.friction`,
:mod:`stagelab.signals`, :mod:`stagelab.control`, :mod:`stagelab.sweep`.

Importing the package turns off the colouring of numba's error messages
(``NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING=1`` unless already set; numba reads
it when it is first imported): while typing a kernel numba builds an error
message for every overload it tries and rejects, and each coloured one
re-initialises colorama, a few tenths of a second of a first compile.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")  # before any stagelab module imports numba

from stagelab.config import Reader, StageDocument, bundled_stages, load_stage
from stagelab.errors import ModelError, SimulationError, StageConfigError, StagelabError

__all__ = [
    "__version__",
    "load_stage",
    "bundled_stages",
    "StageDocument",
    "Reader",
    "StagelabError",
    "StageConfigError",
    "ModelError",
    "SimulationError",
]


def __getattr__(name: str) -> str:
    """``__version__``, read from the installed distribution on first use (the lookup scans every one on the path)."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import metadata  # importlib.metadata (and the email parser it imports) only when asked

    try:
        value = metadata.version("stagelab")
    except metadata.PackageNotFoundError:  # running from a source tree
        value = "0.0.0+src"
    globals()["__version__"] = value
    return value
