"""[Cho2022] Figs. 10, 11, 12, 16, 18-21, 23 and 28 reproduced as PNG, each with its status.

A figure's status is the status of the table it plots (Fig. 11 = Table 3,
Fig. 16 and 20 = Table 9, Fig. 18 = Table 7, Fig. 19 = Table 8, Fig. 21 =
Table 10, Fig. 28 = the repeatability table): its cells are that table's
cells. Figs. 12 and 23 plot values the paper states only in the text; their
cells compare with those statements.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any, Callable

import numpy as np

from stagelab.fileio import atomic_save_figure
from stagelab.lmstage import LMStage, Numerics, pack, simulate, simulate_batch
from stagelab.reproduce.cho2022.cm_cs import table7, table8
from stagelab.reproduce.cho2022.grids import settling_grid, stage_of, yaw_grid
from stagelab.reproduce.cho2022.pa import table9, table10
from stagelab.reproduce.cho2022.paper import PAPER, STUDY, TOL
from stagelab.reproduce.cho2022.repeatability import repeatability_table
from stagelab.reproduce.cho2022.yaw_tables import table3
from stagelab.results import Cell, Table, derive_status, within
from stagelab.plots.lmstage import family_figure, repeatability_figure, settling_figure, waveforms_figure, yaw_response_figure

__all__ = ["fig10", "figures", "TABLE_OF_FIGURE"]

#: The table each figure plots (its status is that table's).
TABLE_OF_FIGURE = {"Fig. 11": "table3", "Fig. 16": "table9", "Fig. 18": "table7", "Fig. 19": "table8",
                   "Fig. 20": "table9", "Fig. 21": "table10", "Fig. 28": "repeatability"}

Emit = Callable[[Any, str, str, tuple, str], None]


def _study_family(emit: Emit, figure: tuple[str, str], cells: tuple, note: str, x: np.ndarray,
                  panels: dict, paper: tuple[str, Callable[[float], str]], **text: str) -> None:
    """Draw and emit one study figure: ``panels`` of curves over ``x``, with the rows of a paper table as markers.

    ``figure`` is (label, file name); ``paper`` is (table key, row label of a STUDY value); ``text``
    holds ``xlabel``, ``ylabel`` and ``title``.
    """
    key, label = paper
    rows = {label(c): list(PAPER[key][i]) for i, c in enumerate(STUDY)}
    emit(family_figure(x, {}, panels=panels, paper=rows, **text), figure[1], figure[0], cells, note)


def fig10(figures_dir: Path) -> Path:
    """Fig. 10: yaw vs time for FO 20-80 % (No.4, cho2022 formulation), as PNG in ``figures_dir``."""

    base = stage_of("cho2022-no4")
    fos = (0.2, 0.4, 0.6, 0.8)
    results = [simulate(base.with_study(fo=f), "cho2022") for f in fos]
    fig = yaw_response_figure(results, labels=[f"FO {int(f * 100)} %" for f in fos],
                              title="[Cho2022] Fig. 10 reproduced: yaw vs time, No.4 (cho2022 formulation)",
                              band=False)  # Fig. 10 has no band; the band of one curve among four misleads (Fig. 12 has it)
    Path(figures_dir).mkdir(parents=True, exist_ok=True)
    path = Path(figures_dir) / "cho2022_fig10_yaw_vs_time.png"
    atomic_save_figure(fig, path, dpi=120)
    return path


def _fig11(emit: Emit, platforms: list[LMStage], names: list[str], cells: tuple) -> None:

    fo = np.round(np.linspace(0.0, 1.0, 11), 10)
    panels = {form: {n: yaw_grid([p.with_study(fo=f) for f in fo], form) * 1e6 for n, p in zip(names, platforms)}
              for form in ("cho2022", "newton-euler")}
    eq10 = [v for f, v in zip(PAPER["table3"]["fo"], PAPER["table3"]["eq10"]) if f > 0]
    fig = family_figure(fo * 100, {}, panels=panels, xlabel="force offset FO [%]", ylabel="convergence yaw angle [urad]",
                        title="[Cho2022] Fig. 11 reproduced: yaw vs FO for platforms No.1-4",
                        paper={names[3]: eq10}, paper_x=[20, 40, 60, 80])
    emit(fig, "cho2022_fig11_yaw_vs_fo.png", "Fig. 11", cells,
         "No.4 is Table 3 (Eq. 10 column); No.1-3 predicted with the same model (the paper shows no numbers)")


def _fig12(emit: Emit, no4: LMStage) -> None:

    runs = {form: simulate(no4.with_study(fo=0.8), form, Numerics(check_convergence=False))
            for form in ("cho2022", "newton-euler")}
    settle = {form: r.settling_time * 1e3 for form, r in runs.items()}
    fig = settling_figure(runs, title="[Cho2022] Fig. 12 reproduced: settling, 0.1 urad band\n(No.4, FO 80 %)",
                          ylim_urad=(5.0, 7.5))
    paper, tol = PAPER["fig12"]["settling_ms"], TOL["fig12"]
    cell = Cell(within(settle["cho2022"], paper, tol), reason=f"outside {tol:.0%} of the text's 'about 33 ms'")
    emit(fig, "cho2022_fig12_settling.png", "Fig. 12", (cell,),
         f"settling {settle['cho2022']:.1f} ms (cho2022, accurate numerics, c = 10 N s/mm) against the paper's 'about 33 ms'")


def _fig16(emit: Emit, platforms: list[LMStage], names: list[str], cells: tuple) -> None:

    pa = np.linspace(0, 20e-6, 5)
    panels = {
        "cho2022, PA on moment arm w (paper)": {
            n: yaw_grid([p.with_study(fo=0.8, pa=x) for x in pa], "cho2022", arm=p.platform.width) * 1e6
            for n, p in zip(names, platforms)},
        "newton-euler, physical PA": {
            n: yaw_grid([p.with_study(fo=0.8, pa=x) for x in pa], "newton-euler") * 1e6 for n, p in zip(names, platforms)},
    }
    fig = family_figure(pa * 1e6, {}, panels=panels, xlabel="parallelism error PA [um]", ylabel="convergence yaw angle [urad]",
                        title="[Cho2022] Fig. 16 reproduced: yaw vs PA at FO 80 %",
                        paper={names[3]: list(PAPER["table9"][0])}, paper_x=[0, 5, 10, 15, 20])
    emit(fig, "cho2022_fig16_yaw_vs_pa.png", "Fig. 16", cells,
         "cho2022 panel with the paper's PA reading (No.4 = Table 9 CS 0 % row); the physical PA gives about a quarter of the slope")


def _fig18_19(emit: Emit, no4: LMStage, cells7: tuple, cells8: tuple) -> None:

    cs = np.array(STUDY)

    def cm_label(cm):
        return f"CM {int(cm * 100)} %"

    panels = {form: {cm_label(cm): yaw_grid([no4.with_study(fo=0.8, cm=cm, cs=c) for c in cs], form) * 1e6 for cm in STUDY}
              for form in ("cho2022", "newton-euler")}
    _study_family(emit, ("Fig. 18", "cho2022_fig18_yaw_cm_cs.png"), cells7,
                  "Table 7 in the cho2022 formulation (CM 100 %/CS 0 % sign misprint); newton-euler: yaw vanishes at CM = FO",
                  cs * 100, panels, ("table7", cm_label), xlabel="centre of stiffness CS [%]",
                  ylabel="convergence yaw angle [urad]", title="[Cho2022] Fig. 18 reproduced: yaw vs CS and CM (No.4, FO 80 %)")
    panels = {
        "cho2022, numerics cho2022 (the paper's)": {
            cm_label(cm): settling_grid([no4.with_study(fo=0.8, cm=cm, cs=c) for c in cs]) * 1e3 for cm in STUDY},
        "newton-euler, accurate numerics": {
            cm_label(cm): settling_grid([no4.with_study(fo=0.8, cm=cm, cs=c) for c in cs], "newton-euler", "accurate") * 1e3
            for cm in STUDY},
    }
    _study_family(emit, ("Fig. 19", "cho2022_fig19_settling_cm_cs.png"), cells8,
                  "Table 8 with the paper's integrator except the CS 80 % column (no transient in the literal model); "
                  "newton-euler panel: accurate integrator, c = 10 N s/mm (predicted)",
                  cs * 100, panels, ("table8", cm_label), xlabel="centre of stiffness CS [%]", ylabel="settling time [ms]",
                  title="[Cho2022] Fig. 19 reproduced: settling time vs CS and CM (No.4, FO 80 %, acceleration held)")


def _fig20_21(emit: Emit, no4: LMStage, cells9: tuple, cells10: tuple) -> None:

    pa = np.linspace(0, 20e-6, 5)
    w = no4.platform.width

    def row(c):
        return [no4.with_study(fo=0.8, cm=c, cs=c, pa=x) for x in pa]

    def label(c):
        return f"CS = CM {int(c * 100)} %"

    panels = {
        "cho2022, PA on moment arm w (paper)": {label(c): yaw_grid(row(c), "cho2022", arm=w) * 1e6 for c in STUDY},
        "newton-euler, physical PA": {label(c): yaw_grid(row(c), "newton-euler") * 1e6 for c in STUDY},
    }
    _study_family(emit, ("Fig. 20", "cho2022_fig20_yaw_pa_cs.png"), cells9,
                  "Table 9 with the arm-w reading except the CS 100 % row (k4 = 0: no PA effect, sign as Table 7)",
                  pa * 1e6, panels, ("table9", label), xlabel="parallelism error PA [um]",
                  ylabel="convergence yaw angle [urad]", title="[Cho2022] Fig. 20 reproduced: yaw vs PA and CS (No.4, FO 80 %)")
    panels = {
        "cho2022, physical PA": {label(c): settling_grid(row(c)) * 1e3 for c in STUDY},
        "cho2022, PA on moment arm w": {label(c): settling_grid(row(c), arm=w) * 1e3 for c in STUDY},
        "newton-euler, physical PA, accurate numerics": {
            label(c): settling_grid(row(c), "newton-euler", "accurate") * 1e3 for c in STUDY},
    }
    _study_family(emit, ("Fig. 21", "cho2022_fig21_settling_pa_cs.png"), cells10,
                  "Table 10 with the physical lever arm: within 5 % at PA 0 and for CS 0 % and 100 %, the CS 20-60 % rows "
                  "2-13 % low at PA > 0, CS = CM 80 % not reproducible (no transient at PA 0, 16-38 % low above); "
                  "newton-euler panel predicted",
                  pa * 1e6, panels, ("table10", label), xlabel="parallelism error PA [um]", ylabel="settling time [ms]",
                  title="[Cho2022] Fig. 21 reproduced: settling time vs PA and CS (No.4, FO 80 %, acceleration held)")


def _fig23_cell(vals: list[float]) -> Cell:
    """The text on Fig. 23: the improved design is opposite in sign and about half; doubling k1, k2 halves it again."""
    lo, hi = TOL["fig23_ratio"]
    ok = vals[0] * vals[1] < 0 and lo < abs(vals[1] / vals[0]) < hi and lo < abs(vals[2] / vals[1]) < hi
    return Cell(ok, reason=f"sign or ratios outside {lo:g}..{hi:g} of the text")


def _fig23(emit: Emit, no4: LMStage) -> None:

    orig = no4.with_study(fo=0.8, cm=0.0, cs=0.0)
    impr = no4.with_study(fo=0.8, cm=0.8, cs=1.0)
    stiff = impr.replace(blocks=tuple(dataclasses.replace(b, stiffness=2 * b.stiffness) if b.stiffness > 0 else b
                                      for b in impr.blocks))
    prof = no4.profile
    t0 = prof.t_acc + prof.t_cruise
    for form in ("cho2022", "newton-euler"):
        p = pack([orig, impr, stiff], form, "accurate")
        res = simulate_batch(p, prof.duration, t_conv=prof.t_acc, record_every=1)
        keep = res.t >= t0 - 0.01
        curves = {
            "original (CS 0 %, CM 0 %)": res.states[0, keep, 4],
            "improved (CS 100 %, CM 80 %)": res.states[1, keep, 4],
            "improved, k1 = k2 doubled": res.states[2, keep, 4],
        }
        fig = waveforms_figure(res.t[keep] - t0, curves,
                               title=f"[Cho2022] Fig. 23 reproduced: yaw during deceleration\n(No.4, FO 80 %, {form})",
                               t_label="time from the start of deceleration")
        vals = [float(v[-1]) for v in curves.values()]
        note = (f"end-of-deceleration yaw {vals[0] * 1e6:.3g} / {vals[1] * 1e6:.3g} / {vals[2] * 1e6:.3g} urad; "
                "paper: improved is opposite in sign and half the original, doubling k1, k2 halves it again")
        if form == "newton-euler":
            cell = Cell(predicted=True)
            note += "; newton-euler predicts almost no yaw once CM = FO (the d'Alembert moment vanishes)"
        else:
            cell = _fig23_cell(vals)
        emit(fig, f"cho2022_fig23_decel_{form}.png", f"Fig. 23 ({form})", (cell,), note)


def _needed_tables(tables: dict[str, Table] | None) -> dict[str, Table]:
    """The tables the figures take their status from, computed where not given."""
    makers = {"table3": table3, "table7": table7, "table8": table8, "table9": table9, "table10": table10,
              "repeatability": repeatability_table}
    tables = dict(tables or {})
    for key in sorted(set(TABLE_OF_FIGURE.values()) - set(tables)):
        tables[key] = makers[key]()
    return tables


def figures(figures_dir: Path, tables: dict[str, Table] | None = None) -> tuple[list[Path], Table]:
    """Write Figs. 11, 12, 16, 18, 19, 20, 21, 23 and 28 as PNG; return the paths and their status table.

    Parameters
    ----------
    figures_dir : Path
        Folder for the PNG files (created).
    tables : dict of str to Table, optional
        The reproduced tables by key; those the figures plot are computed when missing.
    """
    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    tables = _needed_tables(tables)
    paths: list[Path] = []
    rows: list[dict[str, Any]] = []
    all_cells: list[Cell] = []

    def emit(fig, name: str, label: str, cells: tuple, note: str) -> None:
        path = figures_dir / name
        atomic_save_figure(fig, path, dpi=120, format="png")
        paths.append(path)
        all_cells.extend(cells)
        rows.append({"figure": label, "file": str(path), "status": derive_status(cells).value,
                     "note": note})

    platforms = [stage_of(f"cho2022-no{i}") for i in (1, 2, 3, 4)]
    names = [f"No.{i} (l/w {p.platform.length / p.platform.width:.2g})" for i, p in zip((1, 2, 3, 4), platforms)]
    no4 = platforms[3]
    _fig11(emit, platforms, names, tables["table3"].cells)
    _fig12(emit, no4)
    _fig16(emit, platforms, names, tables["table9"].cells)
    _fig18_19(emit, no4, tables["table7"].cells, tables["table8"].cells)
    _fig20_21(emit, no4, tables["table9"].cells, tables["table10"].cells)
    _fig23(emit, no4)
    rep = tables["repeatability"]
    if getattr(rep, "results", None):

        emit(repeatability_figure(rep.results), "cho2022_fig28_repeatability.png", "Fig. 28", rep.cells,
             "simulated with assumed random effects; the paper's scatter comes from a real stage")
    counts = ", ".join(f"{n} {s}" for s, n in Counter(r["status"] for r in rows).items())
    tab = Table("studies_figures", "Figures of the design studies", ["figure", "status", "file", "note"], rows, None,
                f"each figure has the status of the table it plots (Figs. 12, 23: the text's statements); {counts}",
                tuple(all_cells))
    return paths, tab
