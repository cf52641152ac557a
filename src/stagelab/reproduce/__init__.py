"""Reproductions of the papers' tables and figures.

Each module in :data:`REGISTRY` has ``run(figures_dir=None, progress=True)``
returning a :class:`~stagelab.reproduce.common.Reproduction`: for every
table, the paper's value, stagelab's value(s), the relative error and a label
``reproduced`` / ``calibrated`` / ``not reproducible`` with the reason.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from stagelab.errors import StageConfigError
from stagelab.reproduce.common import Reproduction, ReproTable, Status

__all__ = ["REGISTRY", "run_reproduction", "Reproduction", "ReproTable", "Status"]

#: Paper key -> module implementing ``run``.
REGISTRY: dict[str, str] = {
    "cho2022": "stagelab.reproduce.cho2022",
    "pechgraber2025": "stagelab.reproduce.pechgraber2025",
}


def run_reproduction(paper: str, figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Run the reproduction of ``paper`` (a key of :data:`REGISTRY`)."""
    if paper not in REGISTRY:
        raise StageConfigError(f"unknown paper {paper!r}; available: {', '.join(REGISTRY)}")
    module = importlib.import_module(REGISTRY[paper])
    return module.run(figures_dir=figures_dir, progress=progress)
