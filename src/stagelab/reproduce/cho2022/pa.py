"""[Cho2022] Tables 9 and 10: converged yaw and settling time over CS = CM x PA (No.4, FO 80 %).

Table 9 follows the paper only when the rail-offset force ``k4 PA`` acts on
moment arm ``w`` (the rail spacing) instead of block 4's own lever arm: that
reading is chosen to match the paper, so those cells are ``calibrated``.
Table 10 needs the paper's integrator (``numerics="cho2022"``), also chosen
to match the paper; it is read with the physical lever arm, which matches it
better than the arm-w reading (docs/errata.md, erratum 13).
"""

from __future__ import annotations

import numpy as np

from stagelab.lmstage.params import LMStage
from stagelab.reproduce.cho2022.cm_cs import NO_TRANSIENT, cell_row
from stagelab.reproduce.cho2022.grids import pa_grid, settling_grid, stage_of, yaw_grid
from stagelab.reproduce.cho2022.paper import HELD_ACCELERATION, NUMERICS_NOTE, PA_VALUES, PAPER, STUDY, TOL
from stagelab.results import Cell, Table, relative_error, within

__all__ = ["table9", "table10", "ARM_W_NOTE"]

#: What the Table 9 reading chooses to match the paper.
ARM_W_NOTE = "the rail-offset force k4 PA read on moment arm w (the paper's reading) to match Table 9"

#: Why the CS 100 % row of Table 9 cannot be reached.
CS100_ROW = ("CS 100 % (k3 = k4 = 0): k4 PA = 0, so PA has no effect in any reading, and Eq. (10) gives -2.93 urad "
             "(Table 7 prints this case negative too); the printed +2.92..3.08 is not reproducible")


def _table9_cell(cs: float, pa: float, value: float, paper: float) -> tuple[Cell, str]:
    """The cell of Table 9 at (CS, PA) and its row note."""
    rel, ab = TOL["table9"]
    if cs == 1.0:
        return Cell(None, reachable=False, reason=CS100_ROW), CS100_ROW
    ok = within(value, paper, rel, ab)
    cell = Cell(ok, calibrated_by=ARM_W_NOTE if pa > 0 else "", reason=f"outside {rel:.0%} or {ab:g} urad")
    note = ""
    if ok and abs(value - paper) > rel * abs(paper):
        note = (f"within the absolute {ab:g} urad only: the printed {paper:g} is zero to its digits, "
                f"stagelab {value:.3g} urad")
    elif not ok:
        note = cell.reason
    if cell.calibrated_by:
        note = "; ".join(p for p in (note, "k4 PA on moment arm w") if p)
    return cell, note


def table9(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 9: converged yaw over PA (columns) x CS = CM (rows), No.4, FO 80 % [urad]."""
    base = stage_of(stage)
    grid = pa_grid(base)
    stages = [g[2] for g in grid]
    paper_arm = yaw_grid(stages, "cho2022", arm=base.platform.width) * 1e6
    cho_true = yaw_grid(stages, "cho2022") * 1e6
    ne = yaw_grid(stages, "newton-euler") * 1e6
    rows, cells = [], []
    for n, (cs, pa, _) in enumerate(grid):
        paper = PAPER["table9"][STUDY.index(cs)][PA_VALUES.index(pa)]
        cell, note = _table9_cell(cs, pa, float(paper_arm[n]), paper)
        cells.append(cell)
        rows.append(cell_row({"cs": cs, "cm": cs, "pa_um": pa * 1e6}, paper, {
            "cho2022": float(paper_arm[n]), "cho2022_physical_pa": float(cho_true[n]), "newton_euler": float(ne[n]),
            "rel_error": relative_error(float(paper_arm[n]), paper),
        }, cell, note))
    sens = [(rows[i * 5 + 4]["cho2022"] - rows[i * 5]["cho2022"]) / 20 for i in range(5)]
    sens_phys = [(rows[i * 5 + 4]["newton_euler"] - rows[i * 5]["newton_euler"]) / 20 for i in range(5)]
    ratio = float(np.mean(np.array(sens_phys) / np.array(sens)))
    note = (f"cho2022 column: Eq. (10) with the extra force k4 PA on moment arm w (the paper's reading); tolerance 5 % "
            f"or 0.1 urad; the CS 100 % row is not reproducible (k4 = 0). The physical PA (true lever arm) gives "
            f"{ratio:.2f} of the paper's PA sensitivity (newton-euler)")
    return Table.from_cells(
        "table9", "Table 9: converged yaw over CS = CM (rows) x PA (columns), No.4, FO 80 % [urad]",
        ["cs", "pa_um", "paper", "cho2022", "cho2022_physical_pa", "newton_euler", "rel_error", "status"],
        rows, cells, note)


def _table10_cell(cs: float, pa: float, r_true: float | None, r_w: float | None) -> tuple[Cell, str]:
    """The cell of Table 10 at (CS, PA) and its row note."""
    if cs == 0.8 and pa == 0:
        reason = NO_TRANSIENT + ", as Table 8's CS 80 % column"
        return Cell(None, reachable=False, reason=reason), reason
    ok = r_true is not None and abs(r_true) <= TOL["table10"]
    if ok:
        return Cell(True, calibrated_by=NUMERICS_NOTE), ""
    note = (f"{r_true:+.0%} with the physical PA lever arm, {r_w:+.0%} with arm w (the reading that reproduces "
            f"Table 9): no single PA reading fits both tables (docs/errata.md, erratum 13)")
    if cs == 0.8:
        note += "; at CS = CM 80 % the settling is the PA transient alone (none at PA 0)"
    return Cell(False, calibrated_by=NUMERICS_NOTE, reason=f"outside {TOL['table10']:.0%}"), note


def table10(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 10: settling time over PA x CS = CM, No.4, FO 80 %, ``numerics="cho2022"`` [ms]."""
    base = stage_of(stage)
    grid = pa_grid(base)
    stages = [g[2] for g in grid]
    arm_w = settling_grid(stages, arm=base.platform.width) * 1e3
    arm_true = settling_grid(stages) * 1e3
    ne = settling_grid(stages, "newton-euler", "accurate") * 1e3
    rows, cells = [], []
    for n, (cs, pa, _) in enumerate(grid):
        paper = PAPER["table10"][STUDY.index(cs)][PA_VALUES.index(pa)]
        r_true = relative_error(float(arm_true[n]), paper)
        r_w = relative_error(float(arm_w[n]), paper)
        cell, note = _table10_cell(cs, pa, r_true, r_w)
        cells.append(cell)
        rows.append(cell_row({"cs": cs, "cm": cs, "pa_um": pa * 1e6}, paper, {
            "cho2022": float(arm_true[n]), "cho2022_pa_arm_w": float(arm_w[n]), "newton_euler_accurate": float(ne[n]),
            "rel_error": r_true, "rel_error_pa_arm_w": r_w,
        }, cell, note))
    n_loose = sum(r["rel_error"] is not None and abs(r["rel_error"]) <= TOL["table10_loose"] for r in rows)
    return Table.from_cells(
        "table10", "Table 10: settling time over CS = CM (rows) x PA (columns), No.4, FO 80 % [ms]",
        ["cs", "pa_um", "paper", "cho2022", "cho2022_pa_arm_w", "newton_euler_accurate", "rel_error", "status"],
        rows, cells,
        f"numerics='cho2022' (implicit Euler 40 us, damping as N s/m), acceleration held {HELD_ACCELERATION} s; cho2022 "
        f"column with the physical PA lever arm, which matches Table 10 better than the arm-w reading that matches "
        f"Table 9 (errata); tolerance {TOL['table10']:.0%}; {n_loose}/{len(rows)} within {TOL['table10_loose']:.0%}, "
        f"the CS 20-60 % rows 2-13 % low at PA > 0",
    )
