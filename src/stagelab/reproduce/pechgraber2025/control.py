"""[Pechgraber2025] Secs. 5-6.1, control design: loop table, Fig. 8, the paper's statements.

A section of ``stagelab reproduce pechgraber2025`` (assembled by
:mod:`stagelab.reproduce.pechgraber2025`): :func:`tables` and :func:`figures`.
The crossover of every channel is compared with the paper's 80 Hz; margins
and the tuned controller are predictions (the paper gives none). Statements
about measured structural dynamics are not reachable by the rigid-body model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.loops import analyze_loops, bode_data
from stagelab.dualstage.control.spec import read_controller
from stagelab.dualstage.control.tuning import tune_control
from stagelab.dualstage.model.linear import linear_model
from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.pechgraber2025.paper import CONTROL, TABLE1_CONTROLLER, TOL
from stagelab.results import Cell, Table, relative_error, stated_unit
from stagelab.plots.control import decoupled_plant_figure, loops_figure

__all__ = ["tables", "figures"]

FC_PAPER = CONTROL["crossover_hz"]  # [Hz], Sec. 6.1
FS_PAPER = CONTROL["sampling_rate_hz"]  # [Hz], Sec. 6.1

#: Why the statements on measured structural dynamics cannot be reached.
STRUCTURAL = "measured structural dynamics, absent from the rigid-body linear model (the paper gives no model of them)"


def _loop_rows(analysis_c, analysis_d, label):
    rows = []
    for reg in ("stiction", "sliding"):
        for ch, m in analysis_c.margins[reg].items():
            md = analysis_d.margins[reg][ch]
            rows.append({
                "controller": label, "regime": reg, "channel": ch, "paper_fc_hz": FC_PAPER,
                "fc_hz": m.crossover_hz, "fc_rel_err": relative_error(m.crossover_hz, FC_PAPER),
                "pm_deg": m.phase_margin_deg, "gm_db": m.gain_margin_db, "modulus_margin": m.modulus_margin,
                "fc_hz_discrete": md.crossover_hz, "pm_deg_discrete": md.phase_margin_deg,
                "gm_db_discrete": md.gain_margin_db, "modulus_margin_discrete": md.modulus_margin,
                "stable": bool(analysis_c.siso_stable[reg][ch] and analysis_d.siso_stable[reg][ch]),
            })
    return rows


def _coupling_frequency(md, f):
    """Lowest frequency above which every |G_ij| (i != j) stays below |G_ii| and |G_jj| [Hz]."""
    G = np.abs(md.plant_matrix(f))
    ok = np.ones(f.size, bool)
    for i in range(3):
        for j in range(3):
            if i != j:
                ok &= G[:, i, j] < np.minimum(G[:, i, i], G[:, j, j])
    bad = np.nonzero(~ok)[0]
    return float(f[0]) if bad.size == 0 else (float(f[bad[-1] + 1]) if bad[-1] + 1 < f.size else float("inf"))


def _loops_table(ac, ad, rows: list[dict]) -> Table:
    fcs = [r["fc_hz"] for r in rows]
    tol = TOL["crossover"]
    cells = [Cell(abs(r["fc_rel_err"]) < tol, reason=f"crossover more than {tol:.0%} from 80 Hz") for r in rows]
    cols = ["regime", "channel", "paper_fc_hz", "fc_hz", "fc_rel_err", "pm_deg", "gm_db", "modulus_margin",
            "pm_deg_discrete", "modulus_margin_discrete", "stable"]
    return Table.from_cells(
        "control_loops", "Loop table of Table 1's controller per decoupled channel (Secs. 5.3, 6.1)",
        cols, rows,
        cells,
        f"paper: tuned to f_c = 80 Hz; stagelab: {min(fcs):.1f}-{max(fcs):.1f} Hz on the six decoupled "
        "channels 1/(s^2 + D'_ii s + w_i^2) (the spring of each channel shifts the crossover of the common "
        "unit-mass design). Discrete: fs = 10 kHz, ZOH plant, Tustin with notch pre-warping, one-sample "
        f"delay. MIMO closed loop with the full coupled D' stable: {ac.all_mimo_stable and ad.all_mimo_stable}. "
        "Margins are predictions (the paper gives none)",
    )


def _tuned_table(rows: list[dict]) -> Table:
    tuned, res = tune_control(FC_PAPER, 40.0, stage="pechgraber2025", spec=read_controller("pechgraber2025"),
                              on="unit-mass")
    tc = analyze_loops(tuned)
    td = analyze_loops(tuned, discrete=True, fs=FS_PAPER, delay=True)
    trows = _loop_rows(tc, td, "tuned fc=80 Hz, PM=40 deg")
    p = res["all"].pid
    t1 = TABLE1_CONTROLLER
    better = all(t["modulus_margin"] > b["modulus_margin"] for t, b in zip(trows, rows))
    return Table.from_cells(
        "control_tuned", "Tuned PID (stagelab.control.tune, fc = 80 Hz, PM = 40 deg, Table 1's notches) vs Table 1",
        ["regime", "channel", "fc_hz", "pm_deg", "gm_db", "modulus_margin", "pm_deg_discrete",
         "modulus_margin_discrete", "stable"],
        trows,
        [Cell(predicted=True)] * len(trows),
        f"tuned on the unit-mass channel: kp = {p.kp:.4g}, kI = {p.ki:.4g}, kd = {p.kd:.4g}, "
        f"Tt = {p.tf:.4g} s (Table 1: {t1['kp']:.3g}, {t1['ki']:.3g}, {t1['kd']:.3g}, {t1['tt_s']:.3g}); larger "
        f"modulus margin than Table 1 on every channel: {better}.",
    )


def _statement(statement: str, paper, stagelab: str, cell: Cell) -> tuple[dict, Cell]:
    return {"statement": statement, "paper": paper, "stagelab": stagelab, "status": cell.status.value}, cell


def _statements_table(ctrl, fcs: list[float]) -> Table:
    st = linear_model("pechgraber2025", "stiction")
    f = np.geomspace(1.0, 3000.0, 3000)
    Mi = np.linalg.inv(st.M)
    caughey = float(np.max(np.abs(st.D @ Mi @ st.K - st.K @ Mi @ st.D)) / np.max(np.abs(st.D @ Mi @ st.K)))
    modal_max = max(float(np.max(md.frequencies_hz)) for md in (ctrl.stiction, ctrl.sliding))
    unit = max(float(np.max(np.abs(md.U.T @ md.M @ md.U - np.eye(3)))) for md in (ctrl.stiction, ctrl.sliding))
    blend = ctrl.blend_check()
    fc_ok = all(abs(relative_error(x, FC_PAPER)) < TOL["crossover"] for x in fcs)
    unreachable = Cell(None, reachable=False, reason=STRUCTURAL)
    items = [
        _statement("crossover frequency f_c [Hz] (Sec. 6.1)", FC_PAPER, f"{min(fcs):.1f} .. {max(fcs):.1f}",
                   Cell(fc_ok, reason=f"a crossover more than {TOL['crossover']:.0%} from 80 Hz")),
        _statement("structural modes beyond 150 Hz (Sec. 5.3) / 240 Hz (Sec. 6.1)",
                   f"{CONTROL['structural_modes_fig8_hz']:g} / {CONTROL['structural_modes_hz']:g}",
                   f"not in the rigid-body model (highest modal frequency {modal_max:.1f} Hz); Table 1's lowest "
                   f"notch {min(n.f0 for n in ctrl.controllers[0].notches):g} Hz", unreachable),
        _statement("mass lines aligned by U^T M_r U = I (same controller on every channel)", "I",
                   f"max |U^T M U - I| = {unit:.1e}", Cell(unit < TOL["mass_lines"], reason="U^T M U is not I")),
        _statement("D not decoupled: D M^-1 K != K M^-1 D (Sec. 5.1)", "!=",
                   f"relative residual {caughey:.2f}; max D' coupling stiction "
                   f"{ctrl.stiction.max_residual_coupling:.2f}, sliding {ctrl.sliding.max_residual_coupling:.2f}",
                   Cell(caughey > 1e-6, reason="D M^-1 K = K M^-1 D")),
        _statement("cross-coupling below the diagonal up to ~200 Hz (Sec. 5.3, measured)",
                   f"~{CONTROL['coupling_below_diagonal_hz']:g} Hz",
                   f"model: off-diagonal below diagonal above {_coupling_frequency(ctrl.stiction, f):.0f} Hz "
                   f"(stiction), {_coupling_frequency(ctrl.sliding, f):.0f} Hz (sliding); the model's only "
                   "coupling is D', the measured one includes structural modes", unreachable),
        _statement("G_33 sliding: k1 vanishes, only viscous cart friction (Sec. 5.3)", "w_3 = 0",
                   f"w_3^2 = {ctrl.sliding.omega2[2]:.2e} 1/s^2, D'_33 = {ctrl.sliding.D_prime[2, 2]:.3g} 1/s "
                   "(r_v assumed)", Cell(abs(ctrl.sliding.omega2[2]) < 1e-6, reason="w_3 is not 0")),
        _statement("cross-fade U by Eq. (28), T = 1 s (Sec. 6.3): blend stays invertible", "-",
                   f"min singular value over the blend {blend.min_sv_measurement:.3g} "
                   f"(endpoints {min(blend.endpoint_sv_measurement):.3g})", Cell(predicted=True)),
    ]
    rows, cells = zip(*items)
    return Table.from_cells("control_statements", "Statements of Secs. 5-6.1 on the control design",
                            ["statement", "paper", "stagelab", "status"], list(rows), cells,
                            "rows marked 'not reproducible' concern measured structural dynamics absent from the "
                            "rigid-body linear model", row_units=[stated_unit(r["statement"]) for r in rows])


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[Table]:
    """The control tables: Table 1's loop table, tuned vs Table 1, the paper's statements."""
    ctrl = build_control("pechgraber2025", read_controller("pechgraber2025"))
    ac = analyze_loops(ctrl)
    ad = analyze_loops(ctrl, discrete=True, fs=FS_PAPER, delay=True)
    rows = _loop_rows(ac, ad, "Table 1")
    return [_loops_table(ac, ad, rows), _tuned_table(rows), _statements_table(ctrl, [r["fc_hz"] for r in rows])]


def figures(figures_dir: Path | None) -> list[Path]:
    """Fig. 8-style decoupled plant and the loop Bode plot, written to ``figures_dir``."""
    if figures_dir is None:
        return []

    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    ctrl = build_control("pechgraber2025", read_controller("pechgraber2025"))
    data = bode_data(ctrl)
    out = []
    p = figures_dir / "pechgraber2025_fig8_decoupled_plant.png"
    atomic_save_figure(decoupled_plant_figure(data), p, dpi=110)
    out.append(p)
    p = figures_dir / "pechgraber2025_control_loops.png"
    atomic_save_figure(loops_figure(data, analyze_loops(ctrl)), p, dpi=110)
    out.append(p)
    return out
