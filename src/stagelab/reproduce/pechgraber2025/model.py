"""[Pechgraber2025] plant-model section: Eqs. (23)-(25) printed vs derived, modal table, design claims.

The derived matrices come from linearising the SymPy-derived nonlinear model
(Eq. (21)); the printed ones are the transcription of the paper
(:func:`stagelab.dualstage.model.linear.paper_matrices`). Every entry is
compared; disagreements carry the derived expression (also in docs/errata.md).
An entry printed wrong or not printed is not reachable (the paper contradicts
or omits it); the table's status derives from the entries that are.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stagelab.dualstage import DualStage, linear_model, load, paper_matrices
from stagelab.dualstage.model import equations as model_equations
from stagelab.dualstage.model.analysis import gravity_preload_effect, linearisation_check, modes
from stagelab.dualstage.model.linear import matrix_entry_unit
from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.pechgraber2025.paper import TOL
from stagelab.results import Cell, Table, relative_error, stated_unit
from stagelab.plots.dualstage import friction_figure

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


def _derived(stage: DualStage) -> dict[str, np.ndarray]:
    st = linear_model(stage, "stiction")
    sl = linear_model(stage, "sliding")
    return {"M": st.M, "K_st": st.K, "K_sl": sl.K, "D_st": st.D, "W_r": st.W, "D_sl": sl.D}


def _entry(pv: float, dv: float) -> tuple[str, Cell]:
    """Verdict and cell of one printed entry ``pv`` against the derived ``dv``."""
    rel, ab = TOL["matrix"]
    if math.isnan(pv):
        return "missing in print", Cell(None, reachable=False, reason="missing in the print")
    if math.isclose(pv, dv, rel_tol=rel, abs_tol=ab):
        return "agrees", Cell(True)
    verdict = "sign erratum" if math.isclose(pv, -dv, rel_tol=rel) else "erratum"
    return verdict, Cell(None, reachable=False, reason="printed wrong (erratum, docs/errata.md): the derived expression is given")


def matrix_comparison(stage: DualStage | None = None) -> Table:
    """Every entry of the printed M_r, K^st, K^sl, D, W_r against the derived one."""
    stage = stage or load("pechgraber2025")
    printed = paper_matrices(stage)
    derived = _derived(stage)
    rows, cells = [], []
    for pkey, plabel, dkey in _PAIRS:
        P, Dm = printed[pkey], derived[dkey]
        for i in range(3):
            for j in range(3):
                pv, dv = float(P[i, j]), float(Dm[i, j])
                verdict, cell = _entry(pv, dv)
                cells.append(cell)
                rows.append({
                    "matrix": plabel,
                    "entry": f"{_COORDS[i]},{_COORDS[j] if pkey != 'W_r' else ('F_a', 'F_b', 'F_c')[j]}",
                    "paper": None if math.isnan(pv) else pv,
                    "derived": dv,
                    "rel_error": None if math.isnan(pv) else relative_error(pv, dv),
                    "derived_expression": DERIVED_EXPRESSIONS[(dkey, i, j)],
                    "status": verdict,
                })
    n = {v: sum(r["status"] == v for r in rows) for v in ("agrees", "missing in print")}
    n_bad = len(rows) - sum(n.values())
    note = (f"{n['agrees']} entries agree, {n_bad} printed wrong, {n['missing in print']} missing in the print; derived "
            "from the SymPy Lagrangian model (Eq. (21)) linearised at rest; see docs/errata.md. The sliding D "
            "(r_v + 4 d2/B^2 on y1, y2; d1 drops out) is not printed at all")
    units = [matrix_entry_unit(r["matrix"], *r["entry"].split(",")) for r in rows]
    return Table.from_cells("matrices", "Eqs. (23)-(25): printed vs derived matrix entries (SI)",
                            ["matrix", "entry", "paper", "derived", "rel_error", "status", "derived_expression"],
                            rows, cells, note, row_units=units)


def modal_table(stage: DualStage | None = None) -> Table:
    """Eigenfrequencies and damping ratios of the stiction, sliding and full models (predicted)."""
    stage = stage or load("pechgraber2025")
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
    return Table.from_cells("modes", "Modal table (Eqs. (26)-(27)): stiction, sliding, full 5-coordinate model",
                            ["regime", "mode", "f_hz", "damping_ratio", "stability"], rows,
                            [Cell(predicted=True)] * len(rows), note)


def _claim(claim: str, check: str, value: float, reference: float | None, holds: bool | None, detail: str = "") -> tuple[dict, Cell]:
    """One checked claim: ``holds`` None marks a new finding (no claim to confirm)."""
    if holds is None:
        return {"claim": claim, "check": check, "value": value, "reference": reference, "status": detail}, Cell(predicted=True)
    status = ("confirmed" if holds else "refuted") + (f"{detail}" if holds and detail else "")
    return ({"claim": claim, "check": check, "value": value, "reference": reference, "status": status},
            Cell(holds, reason="refuted by the bundled stage"))


def claims_table(stage: DualStage | None = None) -> Table:
    """Claims about the [Pechgraber2025] model checked with numbers."""
    s = stage or load("pechgraber2025")
    st = linear_model(s, "stiction")
    res = modes(s)
    W = model_equations.input_matrix(s, np.zeros(5))
    k11, ref13 = float(st.K[0, 0] - s.k1), 2 * s.k2 / s.B**2
    d11, ref19 = float(st.D[0, 0] - s.d1), 2 * s.d2 / s.B**2
    pre = gravity_preload_effect(s)
    dmk = st.D @ np.linalg.solve(st.M, st.K)
    caughey = float(np.linalg.norm(dmk - st.K @ np.linalg.solve(st.M, st.D)) / np.linalg.norm(dmk))
    lin = max(linearisation_check(s).values())
    checks = [
        # Eq. (13): /R is /B -- the printed K entries 2 k2 / B^2 follow only with /B
        ("Eq. (13): k2 ((y1 - y2)/R)^2 means /B", "K11 - k1 = 2 k2/B^2 [N/m]", k11, ref13,
         math.isclose(k11, ref13, rel_tol=1e-9), ""),
        # Eq. (17): friction on the carts, not on the platform
        ("Eq. (17): cart friction acts on yc1, yc2", "W(yc1; F_r1) vs W(y1; F_r1)", float(W[1, 3]), float(W[0, 3]),
         W[1, 3] != 0 and W[0, 3] == 0, " (implemented)"),
        # Eq. (19): 4 d2/B^2 is twice the stiffness convention
        ("Eq. (19): 4 d2/B^2 is 2x the couple F = tau/B", "D11 - d1 vs 2 d2/B^2 [N s/m]", d11, ref19,
         math.isclose(d11 / ref19, 2.0, rel_tol=1e-6), f" (factor {d11 / ref19:.3f}; kept with Table 1's d2)"),
        ("d1 < 0: stiction model still stable", "min stiction damping ratio",
         float(np.nanmin(res["stiction"].damping_ratio)), 0.0, res["stiction"].is_stable(), ""),
        ("d1 < 0: free carts held stable only by friction", "min full-model damping ratio",
         float(np.nanmin(res["full"].damping_ratio)), 0.0, not res["full"].is_stable(), ""),
        ("gravity preload on theta (not in the paper)", "m_p g y_g [N m]", float(pre["torque"]), None, None,
         f"new: held by F_a = F_c = {pre['f0'][0]:.3f} N, F_b = {pre['f0'][1]:.3f} N; adds no stiffness (sum F = 0)"),
        ("Eq. (26) text 'KM^1D' is K M^-1 D", "|D M^-1 K - K M^-1 D| / |D M^-1 K|", caughey, 0.0, caughey > 1e-6,
         ": D is not simultaneously diagonalised (non-zero)"),
        ("the linear models are the linearised nonlinear model (Sec. 3.3)",
         "max rel. diff. FD(Eq. (21)) vs symbolic Eqs. (23)-(25)", lin, 0.0, lin < 1e-6, ""),
    ]
    rows, cells = zip(*(_claim(*c) for c in checks))
    return Table.from_cells("model_claims", "Claims on the [Pechgraber2025] model, checked",
                            ["claim", "check", "value", "reference", "status"], list(rows), cells,
                            "each claim checked with the bundled stage (Table 1)",
                            row_units=[stated_unit(r["check"]) for r in rows])


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[Table]:
    """The plant-model section of the [Pechgraber2025] reproduction."""
    stage = load("pechgraber2025")
    return [matrix_comparison(stage), modal_table(stage), claims_table(stage)]


def friction_curve(stage: DualStage | None = None, v_max: float | None = None, n: int = 801) -> dict:
    """Eq. (22) over cart velocity (the data of Fig. 5) with the stage's (assumed) friction values.

    Parameters
    ----------
    stage : DualStage, optional
        The bundled ``pechgraber2025`` stage by default.
    v_max : float, optional
        Largest cart speed [m/s]; 10 v0 by default.
    n : int
        Number of velocities.
    """
    stage = stage or load("pechgraber2025")
    fr = stage.friction
    v_max = v_max or 10 * fr.v0
    v = np.linspace(-v_max, v_max, n)
    return {"v": v, "F": fr.static(v), "params": {k: getattr(fr, k) for k in ("r_c", "r_s", "r_v", "v0")},
            "source": stage.source("friction.r_c")}


def figures(figures_dir: Path) -> list[Path]:
    """Fig. 5 (static LuGre friction, Eq. (22), assumed values) as a PNG in ``figures_dir``."""

    path = Path(figures_dir) / "pechgraber2025_fig5_friction.png"
    atomic_save_figure(friction_figure(friction_curve()), path, dpi=120)
    return [path]
