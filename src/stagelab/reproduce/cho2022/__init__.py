"""Reproduction of [Cho2022]: Tables 3-5, 7-11, the repeatability test and Figs. 10-28.

Modules, one per table group:

- :mod:`~stagelab.reproduce.cho2022.paper`: the paper's values, tolerances and misprints (the one transcription);
- :mod:`~stagelab.reproduce.cho2022.yaw_tables`: Tables 3, 4, 5 and the literal-reading checks;
- :mod:`~stagelab.reproduce.cho2022.cm_cs`: Tables 7 and 8 (CM x CS);
- :mod:`~stagelab.reproduce.cho2022.pa`: Tables 9 and 10 (CS = CM x PA);
- :mod:`~stagelab.reproduce.cho2022.design`: Table 11 (the improved x stage);
- :mod:`~stagelab.reproduce.cho2022.repeatability`: Figs. 27-28;
- :mod:`~stagelab.reproduce.cho2022.figures`: the figures and their statuses.

Every status is derived from the cells (:func:`stagelab.results.derive_status`).
"""

from __future__ import annotations

from pathlib import Path

from stagelab.progress import task, tick
from stagelab.reproduce.cho2022.cm_cs import table7, table8
from stagelab.reproduce.cho2022.design import table11
from stagelab.reproduce.cho2022.figures import fig10, figures
from stagelab.reproduce.cho2022.pa import table9, table10
from stagelab.reproduce.cho2022.repeatability import repeatability_table
from stagelab.reproduce.cho2022.yaw_tables import literal_reading, table3, table4, table5
from stagelab.results import Reproduction

__all__ = ["run", "TABLES", "table3", "table4", "table5", "table7", "table8", "table9", "table10", "table11",
           "repeatability_table", "literal_reading", "figures"]

#: JSON key -> function computing the table, in report order.
TABLES = {
    "table3": table3,
    "table4": table4,
    "table5": table5,
    "table7": table7,
    "table8": table8,
    "table9": table9,
    "table10": table10,
    "table11": table11,
    "repeatability": repeatability_table,
}


def run(figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Reproduce [Cho2022]: every table of :data:`TABLES`, then the figures into ``figures_dir``.

    Parameters
    ----------
    figures_dir : Path, optional
        Folder for the PNG figures; none are drawn without it.
    progress : bool
        Show a progress bar (one step per table) on a terminal.

    Returns
    -------
    Reproduction
        ``to_json()`` gives ``{"table3": [{"fo", "paper", "cho2022", "newton_euler", ...}], "table4": [...], ...}``.
    """
    rep = Reproduction("Cho2022")
    tables = {}
    with task("reproduce cho2022", total=len(TABLES), enabled=progress):
        for key, make in TABLES.items():
            tables[key] = make()
            tick()
    rep.tables.extend(tables.values())
    if figures_dir is not None:
        rep.figures.append(fig10(Path(figures_dir)))
        paths, status = figures(Path(figures_dir), tables)
        rep.figures.extend(paths)
        rep.tables.append(status)
    return rep
