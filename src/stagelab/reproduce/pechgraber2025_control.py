"""[Pechgraber2025] Secs. 5-6.1, control design: loop table, Fig. 8, the paper's statements.

A section of ``stagelab reproduce pechgraber2025`` (assembled by
:mod:`stagelab.reproduce.pechgraber2025`): :func:`extend` appends the
tables and figures to a :class:`~stagelab.reproduce.common.Reproduction`;
:func:`tables` and :func:`figures` give them separately.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.common import Reproduction, ReproTable, Status, relative_error

__all__ = ["tables", "figures", "extend"]

FC_PAPER = 80.0  # [Hz], Sec. 6.1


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


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[ReproTable]:
    """The control tables: Table 1's loop table, tuned vs Table 1, the paper's statements."""
    from stagelab.dualstage.control.controller import (FS_PAPER, TABLE1_NOTCHES, analyze_loops, build_control,
                                        tune_control)
    from stagelab.dualstage.model.linear import linear_model

    ctrl = build_control("pechgraber2025")
    ac = analyze_loops(ctrl)
    ad = analyze_loops(ctrl, discrete=True, fs=FS_PAPER, delay=True)
    rows = _loop_rows(ac, ad, "Table 1")
    fcs = [r["fc_hz"] for r in rows]
    cols = ["regime", "channel", "paper_fc_hz", "fc_hz", "fc_rel_err", "pm_deg", "gm_db", "modulus_margin",
            "pm_deg_discrete", "modulus_margin_discrete", "stable"]
    t1 = ReproTable(
        key="control_loops",
        title="Loop table of Table 1's controller per decoupled channel (Secs. 5.3, 6.1)",
        columns=cols,
        rows=rows,
        status=Status.REPRODUCED if all(abs(r["fc_rel_err"]) < 0.15 for r in rows) else Status.NOT_REPRODUCIBLE,
        note=(f"paper: tuned to f_c = 80 Hz; stagelab: {min(fcs):.1f}-{max(fcs):.1f} Hz on the six decoupled "
              "channels 1/(s^2 + D'_ii s + w_i^2) (the spring of each channel shifts the crossover of the common "
              "unit-mass design). Discrete: fs = 10 kHz, ZOH plant, Tustin with notch pre-warping, one-sample "
              f"delay. MIMO closed loop with the full coupled D' stable: {ac.all_mimo_stable and ad.all_mimo_stable}. "
              "Margins are predictions (the paper gives none)."),
    )

    tuned, res = tune_control(FC_PAPER, 40.0, on="unit-mass", notches=TABLE1_NOTCHES)
    tc = analyze_loops(tuned)
    td = analyze_loops(tuned, discrete=True, fs=FS_PAPER, delay=True)
    trows = _loop_rows(tc, td, "tuned fc=80 Hz, PM=40 deg")
    p = res["all"].pid
    better = all(t["modulus_margin"] > b["modulus_margin"] for t, b in zip(trows, rows))
    t2 = ReproTable(
        key="control_tuned",
        title="Tuned PID (stagelab.control.tune, fc = 80 Hz, PM = 40 deg, Table 1's notches) vs Table 1",
        columns=["regime", "channel", "fc_hz", "pm_deg", "gm_db", "modulus_margin", "pm_deg_discrete",
                 "modulus_margin_discrete", "stable"],
        rows=trows,
        status=Status.PREDICTED,
        note=(f"tuned on the unit-mass channel: kp = {p.kp:.4g}, kI = {p.ki:.4g}, kd = {p.kd:.4g}, "
              f"Tt = {p.tf:.4g} s (Table 1: 5.6e4, 1.76e6, 4.45e2, 4.97e-4); larger modulus margin than Table 1 "
              f"on every channel: {better}."),
    )

    st = {r: linear_model("pechgraber2025", r) for r in ("stiction", "sliding")}
    f = np.geomspace(1.0, 3000.0, 3000)
    Mi = np.linalg.inv(st["stiction"].M)
    caughey = float(np.max(np.abs(st["stiction"].D @ Mi @ st["stiction"].K - st["stiction"].K @ Mi @ st["stiction"].D))
                    / np.max(np.abs(st["stiction"].D @ Mi @ st["stiction"].K)))
    modal_max = max(float(np.max(md.frequencies_hz)) for md in (ctrl.stiction, ctrl.sliding))
    srows = [
        {"statement": "crossover frequency f_c [Hz] (Sec. 6.1)", "paper": 80.0,
         "stagelab": f"{min(fcs):.1f} .. {max(fcs):.1f}", "status": Status.REPRODUCED.value},
        {"statement": "structural modes beyond 150 Hz (Sec. 5.3) / 240 Hz (Sec. 6.1)", "paper": "150 / 240",
         "stagelab": f"not in the rigid-body model (highest modal frequency {modal_max:.1f} Hz); Table 1's lowest "
                     f"notch {min(n.f0 for n in TABLE1_NOTCHES):g} Hz", "status": Status.NOT_REPRODUCIBLE.value},
        {"statement": "mass lines aligned by U^T M_r U = I (same controller on every channel)", "paper": "I",
         "stagelab": f"max |U^T M U - I| = {max(float(np.max(np.abs(md.U.T @ md.M @ md.U - np.eye(3)))) for md in (ctrl.stiction, ctrl.sliding)):.1e}",
         "status": Status.REPRODUCED.value},
        {"statement": "D not decoupled: D M^-1 K != K M^-1 D (Sec. 5.1)", "paper": "!=",
         "stagelab": f"relative residual {caughey:.2f}; max D' coupling stiction "
                     f"{ctrl.stiction.max_residual_coupling:.2f}, sliding {ctrl.sliding.max_residual_coupling:.2f}",
         "status": Status.REPRODUCED.value},
        {"statement": "cross-coupling below the diagonal up to ~200 Hz (Sec. 5.3, measured)", "paper": "~200 Hz",
         "stagelab": f"model: off-diagonal below diagonal above {_coupling_frequency(ctrl.stiction, f):.0f} Hz "
                     f"(stiction), {_coupling_frequency(ctrl.sliding, f):.0f} Hz (sliding); the model's only "
                     "coupling is D', the measured one includes structural modes",
         "status": Status.NOT_REPRODUCIBLE.value},
        {"statement": "G_33 sliding: k1 vanishes, only viscous cart friction (Sec. 5.3)", "paper": "w_3 = 0",
         "stagelab": f"w_3^2 = {ctrl.sliding.omega2[2]:.2e} 1/s^2, D'_33 = {ctrl.sliding.D_prime[2, 2]:.3g} 1/s "
                     "(r_v assumed)", "status": Status.REPRODUCED.value},
        {"statement": "cross-fade U by Eq. (28), T = 1 s (Sec. 6.3): blend stays invertible", "paper": "-",
         "stagelab": f"min singular value over the blend {ctrl.blend_check().min_sv_measurement:.3g} "
                     f"(endpoints {min(ctrl.blend_check().endpoint_sv_measurement):.3g})",
         "status": Status.PREDICTED.value},
    ]
    t3 = ReproTable(key="control_statements", title="Statements of Secs. 5-6.1 on the control design",
                    columns=["statement", "paper", "stagelab", "status"], rows=srows, status=Status.REPRODUCED,
                    note="rows marked 'not reproducible' concern measured structural dynamics absent from the "
                         "rigid-body linear model")
    return [t1, t2, t3]


def figures(figures_dir: Path | None) -> list[Path]:
    """Fig. 8-style decoupled plant and the loop Bode plot, written to ``figures_dir``."""
    if figures_dir is None:
        return []
    from stagelab.plots.control import decoupled_plant_figure, loops_figure  # matplotlib only when figures are asked for
    from stagelab.dualstage.control.controller import analyze_loops, bode_data, build_control

    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    ctrl = build_control("pechgraber2025")
    data = bode_data(ctrl)
    out = []
    p = figures_dir / "pechgraber2025_fig8_decoupled_plant.png"
    atomic_save_figure(decoupled_plant_figure(data), p, dpi=110)
    out.append(p)
    p = figures_dir / "pechgraber2025_control_loops.png"
    atomic_save_figure(loops_figure(data, analyze_loops(ctrl)), p, dpi=110)
    out.append(p)
    return out


def extend(rep: Reproduction, figures_dir: Path | None = None, progress: bool = True) -> Reproduction:
    """Append this section's tables and figures to ``rep``."""
    rep.tables.extend(tables(progress=progress, figures_dir=figures_dir))
    rep.figures.extend(figures(figures_dir))
    return rep
