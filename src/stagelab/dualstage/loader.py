"""The one way to a :class:`~stagelab.dualstage.params.DualStage`: :func:`load`."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from stagelab.config import StageDocument, load_stage
from stagelab.dualstage.params import DualStage
from stagelab.errors import StageConfigError

__all__ = ["load"]


def load(stage: "str | Path | StageDocument | DualStage" = "pechgraber2025", overrides: Sequence[str] = ()) -> DualStage:
    """A dual-stage parameter set from a bundled name, a stage file or a stage document.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
        ``"pechgraber2025"`` (bundled), the path of a TOML file, a document
        read with :func:`stagelab.config.load_stage`, or a :class:`DualStage`
        (returned as it is).
    overrides : sequence of str
        ``"dotted.key=VALUE"`` overrides, e.g. ``"flexure.k1=50 kN/m"``.

    Returns
    -------
    DualStage
        Validated parameters [SI]; errors name the stage-file key.
    """
    if isinstance(stage, DualStage):
        if overrides:
            raise StageConfigError(f"overrides apply to a stage name or file, received a DualStage and {list(overrides)!r}",
                                   key="overrides")
        return stage
    return DualStage.from_document(load_stage(stage, overrides))
