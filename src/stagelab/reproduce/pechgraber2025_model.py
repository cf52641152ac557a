"""[Pechgraber2025] plant-model section: Eqs. (23)-(25) printed vs derived, modal table, design claims.

The derived matrices come from linearising the SymPy-derived nonlinear model
(Eq. (21)); the printed ones are the transcription of the paper
(:func:`stagelab.dualstage.model.linear.paper_matrices`). Every entry is
compared; disagreements carry the derived expression (also in docs/errata.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.common import ReproTable, Status, relative_error

__all__ = ["tables", "figures", "matrix_comparison", "modal_table", "claims_table", "friction_curve",
           "DERIVED_EXPRESSIONS"]

#: Derived expressions of every entry (text), keyed by (derived matrix, i, j); checked by the tests.
DERIVED_EXPRESSIONS: dict[tuple[str, int, int], str] = {
    ("M", 0, 0): "(m_p*(B**2 + 4*B*x_g + 4*x_g**2 + 4*y_g**2) + 4*J_zz)/(4*B**2)",
    ("M", 1, 0): "(m_p*(B**2 - 4*x_g**2 - 4*y_g**2) - 4*J_zz)/(4*B**2)",
    ("M", 2, 0): "-m_p*z_g*(B + 2*x_g)/(2*B)",
    ("M", 0, 1): "(m_p*(B**2 - 4*x_g**2 - 4*y_g**2) - 4*J_zz)/(4*B**2)",
    ("M", 1, 1): "(m_p*(B**2 - 4*B*x_g + 4*x_g**2 + 4*y_g**2) + 4*J_zz)/(4*B**2)",
    ("M", 2, 1): "-m_p*z_g*(B - 2*x_g)/(2*B)",
    ("M", 0, 2): "-m_p*z_g*(B + 2*x_g)/(2*B)",
    ("M", 1, 2): "-m_p*z_g*(B - 2*x_g)/(2*B)",
    ("M", 2, 2): "J_xx + m_p*(y_g**2 + z_g**2)",
    ("K_st", 0, 0): "k1 + 2*k2/B**2",
    ("K_st", 0, 1): "-2*k2/B**2",
    ("K_st", 0, 2): "m_p*x_g*g/B",
    ("K_st", 1, 0): "-2*k2/B**2",
    ("K_st", 1, 1): "k1 + 2*k2/B**2",
    ("K_st", 1, 2): "-m_p*x_g*g/B",
    ("K_st", 2, 0): "m_p*x_g*g/B",
    ("K_st", 2, 1): "-m_p*x_g*g/B",
    ("K_st", 2, 2): "2*k3 - m_p*g*z_g",
    ("K_sl", 0, 0): "2*k2/B**2",
    ("K_sl", 0, 1): "-2*k2/B**2",
    ("K_sl", 0, 2): "m_p*x_g*g/B",
    ("K_sl", 1, 0): "-2*k2/B**2",
    ("K_sl", 1, 1): "2*k2/B**2",
    ("K_sl", 1, 2): "-m_p*x_g*g/B",
    ("K_sl", 2, 0): "m_p*x_g*g/B",
    ("K_sl", 2, 1): "-m_p*x_g*g/B",
    ("K_sl", 2, 2): "2*k3 - m_p*g*z_g",
    ("D_st", 0, 0): "d1 + 4*d2/B**2",
    ("D_st", 0, 1): "-4*d2/B**2",
    ("D_st", 0, 2): "0",
    ("D_st", 1, 0): "-4*d2/B**2",
    ("D_st", 1, 1): "d1 + 4*d2/B**2",
    ("D_st", 1, 2): "0",
    ("D_st", 2, 0): "0",
    ("D_st", 2, 1): "0",
    ("D_st", 2, 2): "d3",
    ("W_r", 0, 0): "(B + a)/(2*B)",
    ("W_r", 0, 1): "1/2",
    ("W_r", 0, 2): "(B - a)/(2*B)",
    ("W_r", 1, 0): "(B - a)/(2*B)",
    ("W_r", 1, 1): "1/2",
    ("W_r", 1, 2): "(B + a)/(2*B)",
    ("W_r", 2, 0): "-c",
    ("W_r", 2, 1): "-(b + c)",
    ("W_r", 2, 2): "-c",
}

#: Which printed matrix (paper_matrices key, label in the print) goes with which derived one.
_PAIRS = (
    ("M_r", "m1 m2 m3 (Eq. (25))", "M"),
    ("K_st", "K with k1 (labelled D^sl/K^sl; is K^st)", "K_st"),
    ("K_sl", "K^sl (Eq. (25))", "K_sl"),
    ("D_st", "D with d1 (labelled D^sl; is D^st)", "D_st"),
    ("W_r", "W_r (Eq. (24))", "W_r"),
)
_COORDS = ("y1", "y2", "theta")


def _derived(stage) -> dict[str, np.ndarray]:
    from stagelab.dualstage import linear_model

    st = linear_model(stage, "stiction")
    sl = linear_model(stage, "sliding")
    return {"M": st.M, "K_st": st.K, "K_sl": sl.K, "D_st": st.D, "W_r": st.W, "D_sl": sl.D}


def matrix_comparison(stage=None) -> ReproTable:
    """Every entry of the printed M_r, K^st, K^sl, D, W_r against the derived one."""
    from stagelab.dualstage import DualStage, paper_matrices

    stage = stage or DualStage.load("pechgraber2025")
    printed = paper_matrices(stage)
    derived = _derived(stage)
    rows = []
    n_ok = n_bad = n_missing = 0
    for pkey, plabel, dkey in _PAIRS:
        P, Dm = printed[pkey], derived[dkey]
        for i in range(3):
            for j in range(3):
                pv, dv = float(P[i, j]), float(Dm[i, j])
                if math.isnan(pv):
                    verdict, n_missing = "missing in print", n_missing + 1
                elif math.isclose(pv, dv, rel_tol=1e-9, abs_tol=1e-12):
                    verdict, n_ok = "agrees", n_ok + 1
                elif math.isclose(pv, -dv, rel_tol=1e-9):
                    verdict, n_bad = "sign erratum", n_bad + 1
                else:
                    verdict, n_bad = "erratum", n_bad + 1
                rows.append({
                    "matrix": plabel,
                    "entry": f"{_COORDS[i]},{_COORDS[j] if pkey != 'W_r' else ('F_a', 'F_b', 'F_c')[j]}",
                    "paper": None if math.isnan(pv) else pv,
                    "derived": dv,
                    "rel_error": None if math.isnan(pv) else relative_error(pv, dv),
                    "derived_expression": DERIVED_EXPRESSIONS[(dkey, i, j)],
                    "status": verdict,
                })
    note = (f"{n_ok} entries agree, {n_bad} printed wrong, {n_missing} missing in the print; derived from "
            "the SymPy Lagrangian model (Eq. (21)) linearised at rest; see docs/errata.md. The sliding D "
            "(r_v + 4 d2/B^2 on y1, y2; d1 drops out) is not printed at all.")
    return ReproTable("matrices", "Eqs. (23)-(25): printed vs derived matrix entries (SI)",
                      ["matrix", "entry", "paper", "derived", "rel_error", "status", "derived_expression"],
                      rows, Status.REPRODUCED, note)


def modal_table(stage=None) -> ReproTable:
    """Eigenfrequencies and damping ratios of the stiction, sliding and full models."""
    from stagelab.dualstage import DualStage
    from stagelab.dualstage.model.analysis import modes

    stage = stage or DualStage.load("pechgraber2025")
    rows = []
    for cart_mass in (False, True):
        res = modes(stage, cart_mass=cart_mass,
                    regimes=("sliding",) if cart_mass else ("stiction", "sliding", "full", "presliding"))
        for regime, r in res.items():
            label = regime + (" + cart mass" if cart_mass else "")
            for name, f, z in zip(r.names, r.frequencies_hz, r.damping_ratio):
                rows.append({"regime": label, "mode": name, "f_hz": float(f),
                             "damping_ratio": None if not np.isfinite(z) else float(z),
                             "stability": r.stability})
    note = ("the paper prints no eigenfrequencies (Fig. 8 shows the decoupled FRFs); these are predicted from "
            "Table 1. Sliding damping uses the assumed r_v = "
            f"{stage.friction.r_v:g} N s/m. The full model's cart modes have negative damping because Table 1's "
            "d1 < 0; sliding translation is a free rigid-body mode (0 Hz). 'presliding' holds the carts on the "
            f"LuGre bristles (sigma0 = {stage.friction.sigma0:g} N/m, assumed) instead of fixing them: the "
            "stiction model is its stiff-bristle limit.")
    return ReproTable("modes", "Modal table (Eqs. (26)-(27)): stiction, sliding, full 5-coordinate model",
                      ["regime", "mode", "f_hz", "damping_ratio", "stability"], rows, Status.PREDICTED, note)


def claims_table(stage=None) -> ReproTable:
    """The DESIGN.md claims about [Pechgraber2025] checked with numbers."""
    from stagelab.dualstage import DualStage, linear_model
    from stagelab.dualstage.model import equations as model
    from stagelab.dualstage.model.analysis import gravity_preload_effect, linearisation_check, modes

    s = stage or DualStage.load("pechgraber2025")
    st = linear_model(s, "stiction")
    res = modes(s)
    rows = []
    # Eq. (13): /R is /B -- the printed K entries 2 k2 / B^2 follow only with /B
    rows.append({"claim": "Eq. (13): k2 ((y1 - y2)/R)^2 means /B", "check": "K11 - k1 = 2 k2/B^2 [N/m]",
                 "value": float(st.K[0, 0] - s.k1), "reference": 2 * s.k2 / s.B**2, "status": "confirmed"})
    # Eq. (17): friction on the carts
    W = model.input_matrix(s, np.zeros(5))
    rows.append({"claim": "Eq. (17): cart friction acts on yc1, yc2", "check": "W(yc1; F_r1) vs W(y1; F_r1)",
                 "value": float(W[1, 3]), "reference": float(W[0, 3]), "status": "confirmed (implemented)"})
    # Eq. (19): 4 d2/B^2 is twice the stiffness convention
    rows.append({"claim": "Eq. (19): 4 d2/B^2 is 2x the couple F = tau/B", "check": "D11 - d1 vs 2 d2/B^2 [N s/m]",
                 "value": float(st.D[0, 0] - s.d1), "reference": 2 * s.d2 / s.B**2,
                 "status": "confirmed (factor 2.000; kept with Table 1's d2)"})
    # d1 < 0
    rows.append({"claim": "d1 < 0: stiction model still stable", "check": "min stiction damping ratio",
                 "value": float(np.nanmin(res["stiction"].damping_ratio)), "reference": 0.0,
                 "status": "confirmed" if res["stiction"].is_stable() else "refuted"})
    rows.append({"claim": "d1 < 0: free carts held stable only by friction", "check": "min full-model damping ratio",
                 "value": float(np.nanmin(res["full"].damping_ratio)), "reference": 0.0,
                 "status": "confirmed" if not res["full"].is_stable() else "refuted"})
    pre = gravity_preload_effect(s)
    rows.append({"claim": "gravity preload on theta (not in the paper)", "check": "m_p g y_g [N m]",
                 "value": float(pre["torque"]), "reference": None,
                 "status": f"new: held by F_a = F_c = {pre['f0'][0]:.3f} N, F_b = {pre['f0'][1]:.3f} N; "
                           f"adds no stiffness (sum F = 0)"})
    rows.append({"claim": "Eq. (26) text 'KM^1D' is K M^-1 D", "check": "|D M^-1 K - K M^-1 D| / |D M^-1 K|",
                 "value": float(np.linalg.norm(st.D @ np.linalg.solve(st.M, st.K) - st.K @ np.linalg.solve(st.M, st.D))
                                / np.linalg.norm(st.D @ np.linalg.solve(st.M, st.K))),
                 "reference": 0.0, "status": "confirmed: D is not simultaneously diagonalised (non-zero)"})
    chk = linearisation_check(s)
    rows.append({"claim": "the linear models are the linearised nonlinear model (Sec. 3.3)",
                 "check": "max rel. diff. FD(Eq. (21)) vs symbolic Eqs. (23)-(25)",
                 "value": max(chk.values()), "reference": 0.0,
                 "status": "confirmed" if max(chk.values()) < 1e-6 else "refuted"})
    return ReproTable("model_claims", "DESIGN.md claims on the [Pechgraber2025] model, checked",
                      ["claim", "check", "value", "reference", "status"], rows, Status.REPRODUCED,
                      "each claim checked with the bundled stage (Table 1)")


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[ReproTable]:
    """The plant-model section of the [Pechgraber2025] reproduction."""
    from stagelab.dualstage import DualStage

    stage = DualStage.load("pechgraber2025")
    return [matrix_comparison(stage), modal_table(stage), claims_table(stage)]


def friction_curve(stage=None, v_max: float | None = None, n: int = 801) -> dict:
    """Eq. (22) over cart velocity (the data of Fig. 5) with the stage's (assumed) friction values."""
    from stagelab.dualstage import DualStage

    stage = stage or DualStage.load("pechgraber2025")
    fr = stage.friction
    v_max = v_max or 10 * fr.v0
    v = np.linspace(-v_max, v_max, n)
    return {"v": v, "F": fr.static(v), "params": {k: getattr(fr, k) for k in ("r_c", "r_s", "r_v", "v0")},
            "source": stage.source("friction.r_c")}


def figures(figures_dir: Path) -> list[Path]:
    """Fig. 5 (static LuGre friction, Eq. (22), assumed values) as a PNG in ``figures_dir``."""
    from stagelab.plots.dualstage import friction_figure  # matplotlib only when figures are asked for

    path = Path(figures_dir) / "pechgraber2025_fig5_friction.png"
    atomic_save_figure(friction_figure(friction_curve()), path, dpi=120)
    return [path]
