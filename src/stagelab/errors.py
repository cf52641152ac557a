"""Exception types of stagelab.

Every error says what was received, what was expected and, where it helps,
what to do. Configuration errors carry the dotted key path of the offending
entry (``blocks[3].x``) so that a user can find it in the stage file.
"""

from __future__ import annotations

__all__ = [
    "StagelabError",
    "StageConfigError",
    "ModelError",
    "SimulationError",
    "FitError",
    "StagelabWarning",
]


class StagelabError(Exception):
    """Base class of every error raised on purpose by stagelab."""


class StageConfigError(StagelabError, ValueError):
    """A stage file, an override or a parameter value is invalid.

    Parameters
    ----------
    message : str
        What was received and what was expected.
    key : str, optional
        Dotted key path of the offending entry, e.g. ``"blocks[3].x"``.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        self.key = key or None
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)


class ModelError(StagelabError, ValueError):
    """A model cannot be built or evaluated for the given parameters."""


class SimulationError(StagelabError, RuntimeError):
    """A simulation failed (diverged, saturated, produced non-finite values)."""


class FitError(StagelabError, RuntimeError):
    """A fit did not converge, or fits the data worse than the threshold asked; nothing is written from it."""


class StagelabWarning(UserWarning):
    """A value that is accepted but unusual (a mass of 20 t on a precision stage): worth a second look.

    The command line shows each as one ``warning:`` line once the command has
    run; a command that fails shows only its error line.
    """
