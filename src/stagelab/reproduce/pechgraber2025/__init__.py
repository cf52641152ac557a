"""Reproduction of [Pechgraber2025], assembled from section modules.

Sections, in report order (:data:`SECTIONS`): the plant model (matrices
printed vs derived, modal table, claims), control (loop table, Fig. 8, the
paper's statements), simulation (calibrated vs predicted figures, velocity
sweep, error budget) and identification (not reproducible without the measured
data; a round-trip check on simulated data beneath).
Each provides ``tables(progress=True, figures_dir=None) -> list[Table]`` and
``figures(figures_dir) -> list[Path]``. The paper's values are in
:mod:`~stagelab.reproduce.pechgraber2025.paper`.
"""

from __future__ import annotations

from pathlib import Path

from stagelab.progress import task, tick
from stagelab.reproduce.pechgraber2025 import control, identify, model, sim
from stagelab.results import Reproduction

__all__ = ["run", "SECTIONS"]

#: Section modules, in report order.
SECTIONS = (model, control, sim, identify)


def run(figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Reproduce [Pechgraber2025]: every section's tables (and figures into ``figures_dir``).

    Parameters
    ----------
    figures_dir : Path, optional
        Where each section writes its PNG figures (none without it).
    progress : bool
        A progress bar of the sections, and the simulation section's messages, on a terminal.
    """
    rep = Reproduction(paper="Pechgraber2025")
    with task("reproduce pechgraber2025", total=len(SECTIONS), enabled=progress):
        for section in SECTIONS:
            rep.tables.extend(section.tables(progress=progress, figures_dir=figures_dir))
            if figures_dir is not None:
                rep.figures.extend(section.figures(Path(figures_dir)))
            tick()
    return rep
