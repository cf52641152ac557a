"""[Cho2022] Tables 7 and 8: converged yaw and settling time over CM x CS (No.4, FO 80 %).

Table 7 is read with accurate numerics at t = 0.1 s; Table 8 needs the
paper's integrator (``numerics="cho2022"``) and a held acceleration, a setting
chosen to match the paper, so its reachable cells are ``calibrated``.
"""

from __future__ import annotations

from typing import Any, Mapping

from stagelab.lmstage.params import LMStage
from stagelab.reproduce.cho2022.grids import cm_cs_grid, settling_grid, stage_of, yaw_grid
from stagelab.reproduce.cho2022.paper import MISPRINTS, NUMERICS_NOTE, PAPER, STUDY, TOL
from stagelab.results import Cell, Table, relative_error, within

__all__ = ["table7", "table8", "cell_row"]

#: Why the CS 80 % column of Table 8 cannot be reached by the literal model.
NO_TRANSIENT = "no transient: the literal model's yaw stays inside the band (drive line = pole)"


def cell_row(coords: Mapping[str, float], paper: float, values: Mapping[str, Any], cell: Cell, note: str | None = None,
             status_suffix: str = "") -> dict:
    """One row of a study table: grid coordinates, the paper's value, the computed columns, status and note.

    ``note`` defaults to the reason of a cell outside its tolerance (empty when within).
    """
    if note is None:
        note = "" if cell.within else cell.reason
    return {**coords, "paper": paper, **values, "status": cell.status.value + status_suffix, "note": note}


def _table7_cell(value: float, target: float) -> Cell:
    rel_tol, abs_tol = TOL["table7"]
    return Cell(
        within(value, target, rel_tol, abs_tol),
        reason="the yaw at t = 0.1 s still carries the unsettled vibration (settling > 100 ms in Table 8): "
        "the cell is the phase of an oscillation, sensitive to any model detail",
    )


def table7(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 7: converged yaw over CM x CS (No.4, FO 80 %) [urad]."""
    grid = cm_cs_grid(stage_of(stage))
    stages = [g[2] for g in grid]
    cho = yaw_grid(stages, "cho2022") * 1e6
    cho_num = yaw_grid(stages, "cho2022", "cho2022") * 1e6
    ne = yaw_grid(stages, "newton-euler") * 1e6
    rows, cells = [], []
    for n, (cm, cs, _) in enumerate(grid):
        paper = PAPER["table7"][STUDY.index(cm)][STUDY.index(cs)]
        misprint = ("table7", cm, cs) in MISPRINTS
        target, note = MISPRINTS[("table7", cm, cs)] if misprint else (paper, "")
        cell = _table7_cell(float(cho[n]), target)
        cells.append(cell)
        if not cell.within:
            note = cell.reason
        rows.append(cell_row({"cm": cm, "cs": cs}, paper, {
            "compared_with": target, "cho2022": float(cho[n]), "cho2022_numerics_cho2022": float(cho_num[n]),
            "newton_euler": float(ne[n]), "rel_error": relative_error(float(cho[n]), target),
            "abs_error": float(cho[n] - target),
        }, cell, note, status_suffix=" (misprint)" if misprint else ""))
    return Table.from_cells(
        "table7", "Table 7: converged yaw over CM (rows) x CS (columns), No.4, FO 80 % [urad]",
        ["cm", "cs", "paper", "cho2022", "cho2022_numerics_cho2022", "newton_euler", "rel_error", "abs_error", "status"],
        rows, cells,
        "tolerance 5 % or 0.1 urad; CM 100 %/CS 0 % compared with +6.02 (sign misprint); newton-euler yaw vanishes at CM = FO",
    )


def table8(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 8: settling time over CM x CS with ``numerics="cho2022"`` [ms]."""
    grid = cm_cs_grid(stage_of(stage))
    stages = [g[2] for g in grid]
    cho = settling_grid(stages, "cho2022", "cho2022") * 1e3
    cho_acc = settling_grid(stages, "cho2022", "accurate") * 1e3
    ne = settling_grid(stages, "newton-euler", "accurate") * 1e3
    tol = TOL["table8"]
    rows, cells = [], []
    for n, (cm, cs, _) in enumerate(grid):
        paper = PAPER["table8"][STUDY.index(cm)][STUDY.index(cs)]
        if cs == 0.8:
            cell = Cell(None, reachable=False, reason=NO_TRANSIENT)
        else:
            cell = Cell(within(float(cho[n]), paper, tol), calibrated_by=NUMERICS_NOTE, reason=f"outside {tol:.0%}")
        cells.append(cell)
        rows.append(cell_row({"cm": cm, "cs": cs}, paper, {
            "cho2022": float(cho[n]), "cho2022_accurate": float(cho_acc[n]), "newton_euler": float(ne[n]),
            "rel_error": relative_error(float(cho[n]), paper),
        }, cell))
    return Table.from_cells(
        "table8", "Table 8: settling time over CM (rows) x CS (columns), No.4, FO 80 % [ms]",
        ["cm", "cs", "paper", "cho2022", "cho2022_accurate", "newton_euler", "rel_error", "status"],
        rows, cells,
        "cho2022 column with numerics='cho2022' and the acceleration held (several paper values exceed the 0.1 s phase); "
        "CS 80 % column not reachable (no transient in the literal model)",
    )
