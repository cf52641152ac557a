"""Reproduction of [Pechgraber2025], assembled from section modules.

Each track of the dual-stage work adds its own section module to
:data:`SECTIONS` (one line): the plant model (matrices printed vs derived,
modal table), control (loop table, Fig. 8), simulation (calibrated vs
predicted figures, velocity sweep) and identification (round trip). A
section module provides ``tables(progress=True, figures_dir=None) ->
list[ReproTable]`` and, optionally, ``figures(figures_dir) -> list[Path]``.
Sections not written yet are skipped.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from stagelab.reproduce.common import Reproduction

__all__ = ["run", "SECTIONS"]

#: Section modules, in report order.
SECTIONS: tuple[str, ...] = (
    "stagelab.reproduce.pechgraber2025_model",
    "stagelab.reproduce.pechgraber2025_control",
    "stagelab.reproduce.pechgraber2025_sim",
    "stagelab.reproduce.pechgraber2025_identify",
)


def _load(name: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name != name:
            raise
        return None


def run(figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Reproduce [Pechgraber2025]: every available section's tables (and figures into ``figures_dir``)."""
    rep = Reproduction(paper="Pechgraber2025")
    for name in SECTIONS:
        module = _load(name)
        if module is None:
            continue
        rep.tables.extend(module.tables(progress=progress, figures_dir=figures_dir))
        if figures_dir is not None and hasattr(module, "figures"):
            rep.figures.extend(module.figures(Path(figures_dir)))
    return rep
