"""Reproduction of [Cho2022] Tables 3, 4, 5, 7, 8, 9 and 11 (No.4 platform, FO 80 %).

For every cell: the paper's value, the ``cho2022`` formulation (Eq. (10) as
printed), the ``newton-euler`` formulation (stagelab's default), the relative
error of the ``cho2022`` value and a status label. Yaw values are read at the
end of the acceleration phase (t = 0.1 s) with accurate numerics; the
settling times of Tables 5 and 8 need the paper's integrator
(``numerics="cho2022"``: implicit Euler, 40 us, damping read as N s/m) and a
held acceleration, because several of them exceed the 0.1 s acceleration
phase (see docs/errata.md).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

import numpy as np

from stagelab.fileio import atomic_save_figure
from stagelab.lmstage.params import LMStage, load_lmstage
from stagelab.lmstage.model import P
from stagelab.lmstage.simulate import parameter_vector, simulate_batch
from stagelab.reproduce.common import ReproTable, Reproduction, Status, relative_error

__all__ = [
    "run",
    "table3",
    "table4",
    "table5",
    "table7",
    "table8",
    "table9",
    "table11",
    "literal_reading",
    "yaw_grid",
    "settling_grid",
    "PAPER",
    "STUDY_VALUES",
]

STUDY_VALUES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)

#: The paper's numbers (urad, ms), as printed.
PAPER = {
    "table3": {"fo": (0.0, 0.2, 0.4, 0.6, 0.8), "fem": (0.0, 0.0, 2.9, 5.7, 6.7), "eq10": (0.0, 1.5, 3.0, 4.4, 6.0)},
    "table4": {"mu": (0.002, 0.01, 0.02, 0.03, 0.2), "yaw": (5.93, 5.94, 5.96, 5.98, 6.17)},
    "table5": {"damping_Nspmm": (0.01, 0.1, 10.0, 100.0), "settling": (32.02, 32.02, 31.92, 31.87)},
    # rows CM 0..100 %, columns CS 0..100 %
    "table7": (
        (5.96, 5.38, 4.19, 2.39, 0.0012, -2.83),
        (5.96, 5.38, 4.19, 2.40, 0.0018, -3.01),
        (5.96, 5.38, 4.19, 2.40, 0.0021, -2.98),
        (5.96, 5.38, 4.19, 2.40, 0.0020, -2.94),
        (5.96, 5.38, 4.19, 2.40, 0.0020, -2.94),
        (-6.02, 5.40, 4.20, 2.40, 0.0020, -2.94),
    ),
    # rows CS (= CM) 0..100 % (the printed row header "CM" means CS), columns PA 0..20 um
    "table9": (
        (5.96, 26.4, 46.9, 67.4, 87.8),
        (5.38, 21.8, 38.2, 54.6, 71.1),
        (4.19, 16.5, 28.8, 41.1, 53.4),
        (2.40, 10.6, 18.7, 26.9, 35.1),
        (0.002, 4.04, 8.08, 12.1, 16.2),
        (2.92, 2.96, 3.00, 3.04, 3.08),
    ),
    "table11": {"yaw_error_um": 0.67},
    "table8": (
        (33, 42, 58, 77, 54, 162),
        (36, 40, 47, 59, 42, 127),
        (46, 42, 44, 47, 28, 98),
        (61, 52, 47, 43, 25, 74),
        (83, 70, 58, 47, 22, 60),
        (105, 95, 76, 59, 23, 56),
    ),
}

#: Cells judged misprints: (table, cm, cs) -> (value stagelab compares with, reason).
MISPRINTS = {
    ("table7", 1.0, 0.0): (6.02, "sign misprint: CM 100 % / CS 0 % is printed -6.02, every model gives about +6.0 (errata)"),
}

#: Settling window with the acceleration held [s] (Table 8 has settling times up to 162 ms).
HELD_ACCELERATION = 0.4

YAW_TOL = (0.05, 0.1)  # 5 % or 0.1 urad
SETTLING_TOL = 0.10


def _base(stage: str | LMStage = "cho2022-no4") -> LMStage:
    return load_lmstage(stage)


def yaw_grid(
    stages: Iterable[LMStage], formulation: str, numerics: str = "accurate", t_end: float | None = None
) -> np.ndarray:
    """Converged yaw (t = end of acceleration) of many stages in one batch [rad]."""
    stages = list(stages)
    params = np.stack([parameter_vector(s, formulation, numerics) for s in stages])
    prof = stages[0].profile
    method = "auto" if numerics == "accurate" else "implicit-euler"
    res = simulate_batch(params, prof.t_acc if t_end is None else t_end, method=method, t_conv=prof.t_acc)
    return res.yaw


def settling_grid(
    stages: Iterable[LMStage], formulation: str = "cho2022", numerics: str = "cho2022", held: float = HELD_ACCELERATION
) -> np.ndarray:
    """Settling time of the yaw vibration with the acceleration held for ``held`` seconds [s]."""
    stages = list(stages)
    prof = stages[0].profile.step(held)
    params = np.stack([parameter_vector(s, formulation, numerics, prof) for s in stages])
    method = "auto" if numerics == "accurate" else "implicit-euler"
    res = simulate_batch(params, held, method=method, t_conv=held, t_window=held)
    return res.settling_time


def table3(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 3: yaw vs FO (No.4), paper's Eq. (10) column."""
    base = _base(stage)
    fos = PAPER["table3"]["fo"]
    variants = [base.with_study(fo=f) for f in fos]
    cho = yaw_grid(variants, "cho2022") * 1e6
    ne = yaw_grid(variants, "newton-euler") * 1e6
    rows = []
    for i, fo in enumerate(fos):
        paper = PAPER["table3"]["eq10"][i]
        rel = relative_error(cho[i], paper)
        ok = abs(cho[i] - paper) <= max(0.03 * abs(paper), 0.05)  # 2 printed digits
        rows.append(
            {
                "fo": fo,
                "paper": paper,
                "paper_fem": PAPER["table3"]["fem"][i],
                "cho2022": float(cho[i]),
                "newton_euler": float(ne[i]),
                "rel_error": rel,
                "status": (Status.REPRODUCED if ok else Status.NOT_REPRODUCIBLE).value,
            }
        )
    return ReproTable(
        "table3",
        "Table 3: yaw angle vs force offset, No.4 platform [urad]",
        ["fo", "paper", "cho2022", "newton_euler", "rel_error", "paper_fem", "status"],
        rows,
        Status.REPRODUCED,
        "cho2022 = Eq. (10) as printed, open-loop F = m a, yaw at t = 0.1 s; the paper prints 2 digits",
    )


def table4(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 4: converged yaw vs friction coefficient (No.4, FO 80 %)."""
    base = _base(stage)
    mus = PAPER["table4"]["mu"]
    variants = [base.with_study(mu=m) for m in mus]
    cho = yaw_grid(variants, "cho2022") * 1e6
    ne = yaw_grid(variants, "newton-euler") * 1e6
    rows = []
    for i, mu in enumerate(mus):
        paper = PAPER["table4"]["yaw"][i]
        rel = relative_error(cho[i], paper)
        rows.append(
            {
                "mu": mu,
                "paper": paper,
                "cho2022": float(cho[i]),
                "newton_euler": float(ne[i]),
                "rel_error": rel,
                "status": (Status.REPRODUCED if abs(rel) <= 0.01 else Status.NOT_REPRODUCIBLE).value,
            }
        )
    return ReproTable(
        "table4",
        "Table 4: converged yaw vs friction coefficient, No.4, FO 80 % [urad]",
        ["mu", "paper", "cho2022", "newton_euler", "rel_error", "status"],
        rows,
        Status.REPRODUCED,
        "needs the printed lateral -mu m g term of the y-equation (errata)",
    )


def table5(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 5: settling time vs damping coefficient (No.4, FO 80 %)."""
    base = _base(stage)
    cs = PAPER["table5"]["damping_Nspmm"]
    variants = [base.with_study(damping=c * 1e3) for c in cs]
    cho = settling_grid(variants, "cho2022", "cho2022") * 1e3
    cho_acc = settling_grid(variants, "cho2022", "accurate") * 1e3
    ne = settling_grid(variants, "newton-euler", "accurate") * 1e3
    rows = []
    for i, c in enumerate(cs):
        paper = PAPER["table5"]["settling"][i]
        rel = relative_error(cho[i], paper)
        rows.append(
            {
                "damping_Nspmm": c,
                "paper": paper,
                "cho2022": float(cho[i]),
                "cho2022_accurate": float(cho_acc[i]),
                "newton_euler": float(ne[i]),
                "rel_error": rel,
                "status": (Status.REPRODUCED if rel is not None and abs(rel) <= SETTLING_TOL else Status.NOT_REPRODUCIBLE).value,
            }
        )
    return ReproTable(
        "table5",
        "Table 5: settling time vs damping, No.4, FO 80 % [ms]",
        ["damping_Nspmm", "paper", "cho2022", "cho2022_accurate", "newton_euler", "rel_error", "status"],
        rows,
        Status.REPRODUCED,
        "cho2022 column with numerics='cho2022' (implicit Euler 40 us, damping read as N s/m): the numerical damping "
        "sets the paper's settling times; *_accurate / newton_euler columns: accurate integrator, damping in N s/mm",
    )


def _grid_variants(base: LMStage) -> list[tuple[float, float, LMStage]]:
    return [(cm, cs, base.with_study(cm=cm, cs=cs)) for cm in STUDY_VALUES for cs in STUDY_VALUES]


def table7(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 7: converged yaw over CM x CS (No.4, FO 80 %)."""
    base = _base(stage)
    grid = _grid_variants(base)
    stages = [g[2] for g in grid]
    cho = yaw_grid(stages, "cho2022") * 1e6
    cho_num = yaw_grid(stages, "cho2022", "cho2022") * 1e6
    ne = yaw_grid(stages, "newton-euler") * 1e6
    rows = []
    for n, (cm, cs, _) in enumerate(grid):
        paper = PAPER["table7"][STUDY_VALUES.index(cm)][STUDY_VALUES.index(cs)]
        target = paper
        note = ""
        misprint = ("table7", cm, cs) in MISPRINTS
        if misprint:
            target, note = MISPRINTS[("table7", cm, cs)]
        ok = abs(cho[n] - target) <= max(YAW_TOL[0] * abs(target), YAW_TOL[1])
        status = Status.REPRODUCED.value if ok else Status.NOT_REPRODUCIBLE.value
        if misprint:
            status += " (misprint)"
        if not ok:
            note = (
                "the yaw at t = 0.1 s still carries the unsettled vibration (settling > 100 ms in Table 8): "
                "the cell is the phase of an oscillation, sensitive to any model detail"
            )
        rows.append(
            {
                "cm": cm,
                "cs": cs,
                "paper": paper,
                "compared_with": target,
                "cho2022": float(cho[n]),
                "cho2022_numerics_cho2022": float(cho_num[n]),
                "newton_euler": float(ne[n]),
                "rel_error": relative_error(float(cho[n]), target),
                "abs_error": float(cho[n] - target),
                "status": status,
                "note": note,
            }
        )
    return ReproTable(
        "table7",
        "Table 7: converged yaw over CM (rows) x CS (columns), No.4, FO 80 % [urad]",
        ["cm", "cs", "paper", "cho2022", "cho2022_numerics_cho2022", "newton_euler", "rel_error", "abs_error", "status"],
        rows,
        Status.REPRODUCED,
        "tolerance 5 % or 0.1 urad; CM 100 %/CS 0 % compared with +6.02 (sign misprint); newton-euler yaw vanishes at CM = FO",
    )


def table8(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 8: settling time over CM x CS with ``numerics="cho2022"``."""
    base = _base(stage)
    grid = _grid_variants(base)
    stages = [g[2] for g in grid]
    cho = settling_grid(stages, "cho2022", "cho2022") * 1e3
    cho_acc = settling_grid(stages, "cho2022", "accurate") * 1e3
    ne = settling_grid(stages, "newton-euler", "accurate") * 1e3
    rows = []
    for n, (cm, cs, _) in enumerate(grid):
        paper = PAPER["table8"][STUDY_VALUES.index(cm)][STUDY_VALUES.index(cs)]
        rel = relative_error(float(cho[n]), paper)
        if cs == 0.8:
            status, note = Status.NOT_REPRODUCIBLE, "no transient: the literal model's yaw stays inside the band (drive line = pole)"
        elif rel is not None and abs(rel) <= SETTLING_TOL:
            status, note = Status.REPRODUCED, ""
        else:
            status, note = Status.NOT_REPRODUCIBLE, "outside 10 %"
        rows.append(
            {
                "cm": cm,
                "cs": cs,
                "paper": paper,
                "cho2022": float(cho[n]),
                "cho2022_accurate": float(cho_acc[n]),
                "newton_euler": float(ne[n]),
                "rel_error": rel,
                "status": status.value,
                "note": note,
            }
        )
    return ReproTable(
        "table8",
        "Table 8: settling time over CM (rows) x CS (columns), No.4, FO 80 % [ms]",
        ["cm", "cs", "paper", "cho2022", "cho2022_accurate", "newton_euler", "rel_error", "status"],
        rows,
        Status.REPRODUCED,
        "cho2022 column with numerics='cho2022' and the acceleration held (several paper values exceed the 0.1 s phase); "
        "CS 80 % column not reproducible (no transient in the literal model)",
    )


PA_VALUES = (0.0, 5e-6, 10e-6, 15e-6, 20e-6)


def table9(stage: str | LMStage = "cho2022-no4") -> ReproTable:
    """[Cho2022] Table 9: converged yaw over CS (= CM) x PA (No.4, FO 80 %).

    The literal model applies the rail-offset force ``k4 PA`` at block 4 with
    block 4's lever arm; the paper's numbers follow when it acts with the
    lever arm ``w`` (the rail spacing) instead (``cho2022_arm_w``).
    """
    base = _base(stage)
    cases = [(c, pa, base.with_study(cs=c, cm=c, pa=pa)) for c in STUDY_VALUES for pa in PA_VALUES]
    stages = [x[2] for x in cases]
    cho = yaw_grid(stages, "cho2022") * 1e6
    ne = yaw_grid(stages, "newton-euler") * 1e6
    params = np.stack([parameter_vector(x, "cho2022", pa_lever_arm=base.platform.width) for x in stages])
    arm_w = simulate_batch(params, base.profile.t_acc, method="rk4").yaw * 1e6
    rows = []
    for n, (c, pa, _) in enumerate(cases):
        paper = PAPER["table9"][STUDY_VALUES.index(c)][PA_VALUES.index(pa)]
        ok_w = abs(arm_w[n] - paper) <= max(0.05 * abs(paper), 0.1)
        if c == 1.0:
            status = "not reproducible: printed positive, Table 7 gives the same case negative; k4 = 0 so PA cannot act"
        elif pa == 0.0:
            status = Status.REPRODUCED.value
        else:
            status = ("reproduced only with lever arm w" if ok_w else Status.NOT_REPRODUCIBLE.value)
        rows.append(
            {
                "cs": c,
                "pa_um": pa * 1e6,
                "paper": paper,
                "cho2022": float(cho[n]),
                "cho2022_arm_w": float(arm_w[n]),
                "newton_euler": float(ne[n]),
                "rel_error": relative_error(float(arm_w[n]), paper),
                "status": status,
            }
        )
    return ReproTable(
        "table9",
        "Table 9: converged yaw over CS = CM (rows) x PA (columns), No.4, FO 80 % [urad]",
        ["cs", "pa_um", "paper", "cho2022", "cho2022_arm_w", "newton_euler", "rel_error", "status"],
        rows,
        Status.NOT_REPRODUCIBLE,
        "the literal model (block 4's lever arm) gives about 1/4 of the paper's PA sensitivity; the paper's numbers follow "
        "when k4 PA acts with lever arm w (rel_error is for that reading); the CS 100 % row contradicts Table 7",
    )


def table11() -> ReproTable:
    """[Cho2022] Table 11: predicted yaw error of the improved x stage (inputs partly assumed)."""
    from stagelab.lmstage.metrics import yaw_error

    st = _base("cho2022-xstage")
    rows = []
    for form in ("cho2022", "newton-euler"):
        y = float(yaw_grid([st], form)[0])
        e = float(yaw_error(st, y)) * 1e6
        rows.append(
            {
                "formulation": form,
                "paper": PAPER["table11"]["yaw_error_um"],
                "yaw_urad": y * 1e6,
                "yaw_error_um": e,
                "mass_kg_assumed": st.mass,
                "mass_kg_for_paper_value": st.mass * PAPER["table11"]["yaw_error_um"] / abs(e),
                "status": "not reproducible: the x-stage mass and CM are not in the paper",
            }
        )
    return ReproTable(
        "table11",
        "Table 11: yaw error of the improved x stage (cho2022-xstage, assumed mass and CM) [um]",
        ["formulation", "paper", "yaw_urad", "yaw_error_um", "mass_kg_assumed", "mass_kg_for_paper_value", "status"],
        rows,
        Status.NOT_REPRODUCIBLE,
        "yaw error = w theta (Fig. 14); the moving mass and CM that give 0.67 um are not given (the yaw scales with the mass)",
    )


def literal_reading() -> ReproTable:
    """The checks behind docs/errata.md [Cho2022] items 1 and 4 (DESIGN.md: "Eq. (10) read literally").

    Each row drops one piece of the literal reading of Eq. (10) (or replaces the
    open-loop drive by a servo that also pushes against friction) and reports the
    cell of Table 3 or 4 it spoils. Not part of :func:`run`; print it with
    ``python -m stagelab.reproduce.cho2022``.
    """
    from dataclasses import replace

    base = _base()

    def yaw(stage: LMStage, formulation: str = "cho2022", **kw) -> float:
        p = parameter_vector(stage, formulation, **kw)[None]
        return float(simulate_batch(p, stage.profile.t_acc, t_conv=stage.profile.t_acc).yaw[0]) * 1e6

    def row(case, table, cell, paper, stage, **kw):
        value = yaw(stage, **kw)
        rel = relative_error(value, paper)
        tol = 0.03 if table == "table3" else 0.01
        return {
            "case": case,
            "table": table,
            "cell": cell,
            "paper": paper,
            "value": value,
            "rel_error": rel,
            "status": "within the issue's tolerance" if abs(rel) <= tol else f"outside {tol:.0%}",
        }

    mu_lo, mu_hi = base.with_study(mu=0.002), base.with_study(mu=0.2)
    rows = [
        row("literal reading (stagelab's cho2022)", "table3", "FO 80 %", 6.0, base),
        row("without the travel x_p in the lever arms", "table3", "FO 80 %", 6.0, base, travel_in_lever_arms=False),
        row("literal reading (stagelab's cho2022)", "table4", "mu 0.002", 5.93, mu_lo),
        row("without the travel x_p in the lever arms", "table4", "mu 0.002", 5.93, mu_lo, travel_in_lever_arms=False),
        row("literal reading (stagelab's cho2022)", "table4", "mu 0.2", 6.17, mu_hi),
        row("without the lateral -mu m g of the y-equation", "table4", "mu 0.2", 6.17, mu_hi, lateral_mu_mg=False),
    ]
    # y_p(0) = 0 instead of the centre of stiffness (Eq. 16): set the initial pole in the row
    cs80 = base.with_study(cs=0.8)
    p = parameter_vector(cs80, "cho2022")[None]
    p[:, P.YP0] = 0.0
    value = float(simulate_batch(p, cs80.profile.t_acc, t_conv=cs80.profile.t_acc).yaw[0]) * 1e6
    rows.append({"case": "y_p(0) = 0 instead of the centre of stiffness", "table": "table7", "cell": "CM 0 / CS 80 %",
                 "paper": 0.0012, "value": value, "rel_error": relative_error(value, 0.0012),
                 "status": "outside 5 % or 0.1 urad" if abs(value - 0.0012) > 0.1 else "within the tolerance"})
    for fb in (30.0, 50.0):  # a servo also pushes against friction: F = m a + friction
        servo = base.replace(drive=replace(base.drive, mode="servo", bandwidth=2 * math.pi * fb))
        for form in ("cho2022", "newton-euler"):
            value = yaw(servo, form)
            rows.append({"case": f"position servo {fb:g} Hz ({form})", "table": "table3", "cell": "FO 80 %", "paper": 6.0,
                         "value": value, "rel_error": relative_error(value, 6.0),
                         "status": "within the issue's tolerance" if abs(value - 6.0) <= 0.03 * 6.0 else "outside 3%"})
    return ReproTable(
        "literal_reading",
        "Eq. (10) read literally: each piece dropped, and a servo drive, against Tables 3, 4, 7 [urad]",
        ["case", "table", "cell", "paper", "value", "rel_error", "status"],
        rows,
        Status.REPRODUCED,
        "docs/errata.md [Cho2022] items 1 and 4: dropping any piece of the literal reading, or driving with a servo "
        "(F = m a + friction), moves a cell of Table 3, 4 or 7 outside the issue's tolerance",
    )


def _figure(figures_dir: Path) -> Path:
    from stagelab.plots.lmstage import yaw_response_figure  # matplotlib only when figures are asked for
    from stagelab.lmstage.simulate import simulate

    base = _base("cho2022-no4")
    results = [simulate(base.with_study(fo=f), formulation="cho2022") for f in (0.2, 0.4, 0.6, 0.8)]
    fig = yaw_response_figure(results, labels=[f"FO {int(f * 100)} %" for f in (0.2, 0.4, 0.6, 0.8)],
                              title="[Cho2022] Fig. 10 reproduced: yaw vs time, No.4 (cho2022 formulation)",
                              band=False)  # Fig. 10 has no band; the band of one curve among four misleads (Fig. 12 has it)
    figures_dir.mkdir(parents=True, exist_ok=True)
    path = figures_dir / "cho2022_fig10_yaw_vs_time.png"
    atomic_save_figure(fig, path, dpi=120)
    return path


def run(figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Reproduce [Cho2022] Tables 3, 4, 5, 7 and 8, then the design-study section (Tables 9-11).

    :func:`table9` and :func:`table11` here are the yaw-model checks of those
    tables used by the tests and docs/errata.md; the reported Tables 9-11 come
    from :mod:`stagelab.reproduce.cho2022_studies`.

    Returns
    -------
    Reproduction
        ``to_json()`` gives ``{"table3": [{"fo", "paper", "cho2022", "newton_euler", ...}], "table4": [...], ...}``.
    """
    rep = Reproduction("Cho2022")
    steps = (table3, table4, table5, table7, table8)
    for fn in steps:
        tab = fn()
        n_bad = sum(1 for r in tab.rows if str(r["status"]).startswith(Status.NOT_REPRODUCIBLE.value))
        if n_bad and tab.key not in ("table9", "table11"):
            tab.note += f"; {n_bad} of {len(tab.rows)} cells not reproducible (see the row notes and docs/errata.md)"
        rep.tables.append(tab)
    if figures_dir is not None:
        rep.figures.append(_figure(Path(figures_dir)))
    # design-study section (issue 3): Tables 9-11, repeatability, Figs. 11-23
    from stagelab.reproduce import cho2022_studies

    cho2022_studies.extend(rep, figures_dir=figures_dir, progress=progress)
    return rep


if __name__ == "__main__":  # python -m stagelab.reproduce.cho2022: the errata checks of literal_reading()
    from rich.console import Console

    Reproduction("Cho2022", tables=[literal_reading()]).print(Console(width=160))
