"""[Cho2022] Tables 3, 4 and 5 (No.4 platform, FO 80 %) and the literal-reading checks.

For every cell: the paper's value, the ``cho2022`` formulation (Eq. (10) as
printed), the ``newton-euler`` formulation (stagelab's default), the relative
error of the ``cho2022`` value and the cell's status. The settling times of
Table 5 need the paper's integrator (``numerics="cho2022"``): that setting is
chosen to match the paper, so the cells are ``calibrated``.
"""

from __future__ import annotations

import math
from dataclasses import replace

from stagelab.lmstage import LMStage, YawModel, pack, simulate_batch
from stagelab.reproduce.cho2022.grids import settling_grid, stage_of, yaw_grid
from stagelab.reproduce.cho2022.paper import NUMERICS_NOTE, PAPER, TOL
from stagelab.results import Cell, Table, relative_error, within

__all__ = ["table3", "table4", "table5", "literal_reading"]


def _yaw_sweep(base: LMStage, name: str, values, papers, tol: tuple[float, float], extra=None):
    """Rows and cells of a yaw sweep of ``name`` (a study variable) against the printed ``papers`` [urad]."""
    variants = [base.with_study(**{name: v}) for v in values]
    cho = yaw_grid(variants, "cho2022") * 1e6
    ne = yaw_grid(variants, "newton-euler") * 1e6
    rel_tol, abs_tol = tol
    outside = f"outside {rel_tol:.0%}" + (f" or {abs_tol:g} urad" if abs_tol else "")
    rows, cells = [], []
    for i, (v, paper) in enumerate(zip(values, papers)):
        cell = Cell(within(float(cho[i]), paper, rel_tol, abs_tol), reason=outside)
        cells.append(cell)
        rows.append({
            name: v,
            "paper": paper,
            **({} if extra is None else {k: col[i] for k, col in extra.items()}),
            "cho2022": float(cho[i]),
            "newton_euler": float(ne[i]),
            "rel_error": relative_error(cho[i], paper),
            "status": cell.status.value,
        })
    return rows, cells


def table3(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 3: yaw vs FO (No.4), paper's Eq. (10) column [urad]."""
    t3 = PAPER["table3"]
    rows, cells = _yaw_sweep(stage_of(stage), "fo", t3["fo"], t3["eq10"], TOL["table3"], {"paper_fem": t3["fem"]})
    return Table.from_cells(
        "table3", "Table 3: yaw angle vs force offset, No.4 platform [urad]",
        ["fo", "paper", "cho2022", "newton_euler", "rel_error", "paper_fem", "status"],
        rows, cells,
        "cho2022 = Eq. (10) as printed, open-loop F = m a, yaw at t = 0.1 s; the paper prints 2 digits",
    )


def table4(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 4: converged yaw vs friction coefficient (No.4, FO 80 %) [urad]."""
    t4 = PAPER["table4"]
    rows, cells = _yaw_sweep(stage_of(stage), "mu", t4["mu"], t4["yaw"], TOL["table4"])
    return Table.from_cells(
        "table4", "Table 4: converged yaw vs friction coefficient, No.4, FO 80 % [urad]",
        ["mu", "paper", "cho2022", "newton_euler", "rel_error", "status"],
        rows, cells,
        "needs the printed lateral -mu m g term of the y-equation (errata)",
    )


def table5(stage: str | LMStage = "cho2022-no4") -> Table:
    """[Cho2022] Table 5: settling time vs damping coefficient (No.4, FO 80 %) [ms]."""
    base = stage_of(stage)
    cs = PAPER["table5"]["damping_Nspmm"]
    variants = [base.with_study(damping=c * 1e3) for c in cs]
    cho = settling_grid(variants, "cho2022", "cho2022") * 1e3
    cho_acc = settling_grid(variants, "cho2022", "accurate") * 1e3
    ne = settling_grid(variants, "newton-euler", "accurate") * 1e3
    tol = TOL["table5"]
    rows, cells = [], []
    for i, c in enumerate(cs):
        paper = PAPER["table5"]["settling"][i]
        cell = Cell(within(float(cho[i]), paper, tol), calibrated_by=NUMERICS_NOTE, reason=f"outside {tol:.0%}")
        cells.append(cell)
        rows.append({
            "damping_Nspmm": c,
            "paper": paper,
            "cho2022": float(cho[i]),
            "cho2022_accurate": float(cho_acc[i]),
            "newton_euler": float(ne[i]),
            "rel_error": relative_error(cho[i], paper),
            "status": cell.status.value,
        })
    return Table.from_cells(
        "table5", "Table 5: settling time vs damping, No.4, FO 80 % [ms]",
        ["damping_Nspmm", "paper", "cho2022", "cho2022_accurate", "newton_euler", "rel_error", "status"],
        rows, cells,
        "cho2022 column with numerics='cho2022' (implicit Euler 40 us, damping read as N s/m): the numerical damping "
        "sets the paper's settling times, so the cells are calibrated; *_accurate / newton_euler columns: accurate "
        "integrator, damping in N s/mm",
    )


def _yaw(stage: LMStage, formulation: str = "cho2022", **kw) -> float:
    p = pack(stage, YawModel(formulation, **kw))
    return float(simulate_batch(p, stage.profile.t_acc, t_conv=stage.profile.t_acc).yaw[0]) * 1e6


def _literal_row(case: str, table: str, cell: str, paper: float, value: float, rel_tol: float, abs_tol: float = 0.0):
    ok = within(value, paper, rel_tol, abs_tol)
    outside = f"outside {rel_tol:.0%}" + (f" or {abs_tol:g} urad" if abs_tol else "")
    row = {"case": case, "table": table, "cell": cell, "paper": paper, "value": value,
           "rel_error": relative_error(value, paper), "status": "within the tolerance" if ok else outside}
    return row, ok


def literal_reading() -> Table:
    """The checks behind docs/errata.md [Cho2022] errata 1 and 4 (Eq. (10) read literally).

    Each row drops one piece of the literal reading of Eq. (10) (or replaces the
    open-loop drive by a servo that also pushes against friction) and reports the
    cell of Table 3, 4 or 7 it spoils. Not part of :func:`~stagelab.reproduce.cho2022.run`;
    print it with ``python -m stagelab.reproduce.cho2022``. The cells of the
    status are the literal-reading rows; the variants are predictions.
    """
    base = stage_of("cho2022-no4")
    t3, t4 = TOL["table3"][0], TOL["table4"][0]
    mu_lo, mu_hi = base.with_study(mu=0.002), base.with_study(mu=0.2)
    literal = "literal reading (stagelab's cho2022)"
    cases = [
        (literal, "table3", "FO 80 %", 6.0, _yaw(base), t3),
        ("without the travel x_p in the lever arms", "table3", "FO 80 %", 6.0, _yaw(base, travel_in_lever_arms=False), t3),
        (literal, "table4", "mu 0.002", 5.93, _yaw(mu_lo), t4),
        ("without the travel x_p in the lever arms", "table4", "mu 0.002", 5.93, _yaw(mu_lo, travel_in_lever_arms=False), t4),
        (literal, "table4", "mu 0.2", 6.17, _yaw(mu_hi), t4),
        ("without the lateral -mu m g of the y-equation", "table4", "mu 0.2", 6.17, _yaw(mu_hi, lateral_mu_mg=False), t4),
    ]
    rows, cells = [], []
    for case, table, cell, paper, value, tol in cases:
        row, ok = _literal_row(case, table, cell, paper, value, tol)
        rows.append(row)
        cells.append(Cell(ok, reason=f"outside {tol:.0%}") if case == literal else Cell(predicted=True))
    # y_p(0) = 0 instead of the centre of stiffness (Eq. 16): set the initial pole in the row
    cs80 = base.with_study(cs=0.8)
    p = pack(cs80, "cho2022")
    p.column("yp0")[:] = 0.0
    value = float(simulate_batch(p, cs80.profile.t_acc, t_conv=cs80.profile.t_acc).yaw[0]) * 1e6
    rows.append(_literal_row("y_p(0) = 0 instead of the centre of stiffness", "table7", "CM 0 / CS 80 %", 0.0012, value,
                             TOL["table7"][0], TOL["table7"][1])[0])
    cells.append(Cell(predicted=True))
    for fb in (30.0, 50.0):  # a servo also pushes against friction: F = m a + friction
        servo = base.replace(drive=replace(base.drive, mode="servo", bandwidth=2 * math.pi * fb))
        for form in ("cho2022", "newton-euler"):
            rows.append(_literal_row(f"position servo {fb:g} Hz ({form})", "table3", "FO 80 %", 6.0, _yaw(servo, form), t3)[0])
            cells.append(Cell(predicted=True))
    return Table.from_cells(
        "literal_reading",
        "Eq. (10) read literally: each piece dropped, and a servo drive, against Tables 3, 4, 7 [urad]",
        ["case", "table", "cell", "paper", "value", "rel_error", "status"],
        rows, cells,
        "docs/errata.md [Cho2022] errata 1 and 4: dropping any piece of the literal reading, or driving with a servo "
        "(F = m a + friction), moves a cell of Table 3, 4 or 7 outside its tolerance",
    )
