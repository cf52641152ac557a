"""Reproductions of the papers' tables and figures.

Each module in :data:`REGISTRY` has ``run(figures_dir=None, progress=True)``
returning a :class:`~stagelab.results.Reproduction`: for every table, the
paper's value, stagelab's value(s), the relative error and a status derived
from the cells by :func:`stagelab.results.derive_status` (``reproduced`` /
``calibrated`` / ``predicted`` / ``not reproducible``) with the reason;
supporting tables of checks carry no label.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from stagelab.errors import StageConfigError
from stagelab.results import Reproduction

__all__ = ["REGISTRY", "run_reproduction"]

#: Paper key -> module implementing ``run``.
REGISTRY: dict[str, str] = {
    "cho2022": "stagelab.reproduce.cho2022",
    "pechgraber2025": "stagelab.reproduce.pechgraber2025",
}


def run_reproduction(paper: str, figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Run the reproduction of ``paper`` (a key of :data:`REGISTRY`).

    Parameters
    ----------
    paper : str
        A key of :data:`REGISTRY`.
    figures_dir : Path, optional
        Folder for the PNG figures.
    progress : bool
        Show progress messages.
    """
    if paper not in REGISTRY:
        raise StageConfigError(f"unknown paper {paper!r}; available: {', '.join(REGISTRY)}", "paper")
    module = importlib.import_module(REGISTRY[paper])  # the papers' modules are loaded on demand
    return module.run(figures_dir=figures_dir, progress=progress)
