"""[Pechgraber2025] identification section (Section 4, Fig. 6; Section 5.3, Fig. 8).

The paper identifies the stiction-model parameters (Table 1) with MATLAB's
``greyest`` from step-response measurements of the rig. Those measurements
are not published, so Table 1 cannot be re-identified here: the section's
table is ``not reproducible``, one unreachable cell per identified parameter.
Beneath that label the table reports a check of the *workflow*, as a round
trip:

1. the Fig. 6 step experiment for the bundled stage (cart forces below the
   stiction force, :mod:`stagelab.dualstage.identify_experiment`);
2. the data the rig would record, simulated from the bundled stage (Table 1
   values as the truth) with 1 nm interferometer noise per beam;
3. the grey-box fit from initial values 30 % off (random signs, seeded), in
   the time domain (output error, Fig. 6) and in the frequency domain (the
   closed-loop FRF measurement of Section 5.3 simulated, Fig. 8);
4. the estimates against the truth, with their standard errors; each
   recovered parameter is a round-trip check (within ``TOL["round_trip"]``
   of the truth), counted in the note.

The fit summary is a supporting table (round-trip checks only, no label);
the fit to the nonlinear stand-in rig is a prediction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stagelab import sysid
from stagelab.dualstage import identify as idf
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.identify_nonlinear import simulate_record_nonlinear
from stagelab.dualstage.loader import load
from stagelab.dualstage.params import IDENT_PARAM_NAMES
from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.pechgraber2025.paper import TOL
from stagelab.results import Cell, Table, relative_error
from stagelab.plots.sysid import frequency_fit_figure, time_fit_figure

__all__ = ["tables", "figures", "round_trip"]

_NOISE = 1e-9  # interferometer noise per beam [m]
_SEED = 7
_PERTURB = 0.3
_CACHE: dict = {}


def round_trip(noise: float = _NOISE, seed: int = _SEED, perturb: float = _PERTURB, dt: float = 1e-3) -> dict:
    """Run the identification round trip on the bundled stage (cached per arguments).

    Returns
    -------
    dict
        ``truth``, ``initial`` (by name), ``time`` and ``freq`` results
        (:class:`~stagelab.sysid.results.IdentificationResult`), the
        ``experiment`` and the simulated ``data`` record.
    """
    key = (noise, seed, perturb, dt)
    if key in _CACHE:
        return _CACHE[key]
    model = idf.stiction_model("pechgraber2025")
    truth = model.values()
    rng = np.random.default_rng(seed)
    names = list(IDENT_PARAM_NAMES)
    initial = {n: truth[n] * (1 + perturb * rng.choice([-1.0, 1.0])) for n in names}
    exp = step_experiment("pechgraber2025", dt=dt)
    data = idf.simulate_record("pechgraber2025", exp.record, noise=noise, seed=seed)
    t_res = sysid.fit_time_domain(model, data, names, initial)
    frd, info = sysid.simulate_closed_loop_frf(model, noise=idf.sensor_noise_cov("pechgraber2025", noise), seed=seed, dt=dt)
    f_res = sysid.fit_frequency_domain(model, frd, names, initial)
    out = {"truth": truth, "initial": initial, "time": t_res, "freq": f_res, "experiment": exp, "data": data, "frf_info": info}
    _CACHE[key] = out
    return out


def nonlinear_rig(noise: float = _NOISE, seed: int = _SEED, dt: float = 1e-3) -> dict:
    """Fit the linear stiction model to data of the open-loop nonlinear stand-in rig (cached).

    Eq. (21) with dynamic LuGre carts (sigma0, sigma1 assumed) and the beam geometry,
    the same Fig. 6 steps; the fit starts at the truth, so every deviation is the
    bias of the stiction-regime assumption under that friction model.
    """
    key = ("nonlinear", noise, seed, dt)
    if key in _CACHE:
        return _CACHE[key]
    model = idf.stiction_model("pechgraber2025")
    names = [n for n in IDENT_PARAM_NAMES if n != "y_g"]
    exp = step_experiment("pechgraber2025", dt=dt)
    data = simulate_record_nonlinear("pechgraber2025", exp.record, noise=noise, seed=seed)
    # from the truth: the starting stages are not needed (and the equation error does not hold here)
    res = sysid.fit_time_domain(model, data, names, start="initial", horizons=())
    out = {"truth": model.values(), "result": res, "data": data}
    _CACHE[key] = out
    return out


def _nonlinear_table() -> Table:
    nl = nonlinear_rig()
    res, truth, data = nl["result"], nl["truth"], nl["data"]
    rows = [{"parameter": e.name, "unit": e.unit, "truth": truth[e.name], "estimate": e.value, "std": e.std,
             "rel_error": relative_error(e.value, truth[e.name])} for e in res.parameters]
    rows += [{"parameter": f"nrmse {k}", "estimate": v} for k, v in res.nrmse.items()]
    fr = load("pechgraber2025").friction
    note = (
        "PREDICTED, depends on assumptions: data from the open-loop nonlinear model (Eq. (21)) with the stage's "
        f"dynamic LuGre cart friction (sigma0 = {fr.sigma0:g} N/m, sigma1 = {fr.sigma1:g} N s/m, both assumed) "
        "under the same Fig. 6 steps; "
        f"the carts creep up to {1e6 * float(abs(data.carts).max()):.3g} um on their bristles (LuGre drift under the "
        f"oscillating flexure force, peak {data.metadata.get('peak_cart_friction', '?')}). The linear stiction model, "
        "fitted from the truth, then absorbs the cart compliance into k1, k2, m_p and J_zz and misses y1, y2 "
        "(NRMSE above); theta is fitted well. Whether a real rig shows this depends on its guides, which the paper "
        "does not characterise."
    )
    return Table.from_cells("identification_nonlinear_rig",
                            "Stiction-model fit to the nonlinear stand-in rig (dynamic LuGre carts, assumed)",
                            ["parameter", "unit", "truth", "estimate", "std", "rel_error"], rows,
                            [Cell(predicted=True)] * len(rows), note, row_units=[r.get("unit", "-") for r in rows])


#: Why Table 1 cannot be identified again as the paper did (the reason of every paper cell).
UNPUBLISHED = "the measured step responses (Fig. 6) and FRFs (Fig. 8) are not published, so Table 1 cannot be re-identified"


def _workflow_cell(*rel_errors: float | None) -> Cell:
    """A recovered parameter: both domains within the round-trip tolerance of the truth."""
    tol = TOL["round_trip"]
    ok = all(r is not None and abs(r) < tol for r in rel_errors)
    return Cell(ok, workflow=True, reason=f"not recovered within {tol:g} of the truth")


def _check_text(cell: Cell) -> str:
    """The status column of a round-trip row."""
    return "recovered" if cell.within else cell.reason


def _parameter_row(name: str, truth: dict, initial: dict, tr, fr) -> tuple[dict, Cell | None]:
    row = {"parameter": name, "unit": tr.model.unit(name), "truth": truth[name], "initial": initial.get(name)}
    for tag, res in (("time", tr), ("freq", fr)):
        e = res[name] if name in res.free else None
        row[f"{tag}_value"] = None if e is None else e.value
        row[f"{tag}_std"] = None if e is None else e.std
        row[f"{tag}_rel_error"] = None if e is None else relative_error(e.value, truth[name])
        row[f"{tag}_error_over_std"] = None if e is None else ((e.value - truth[name]) / e.std if e.std else None)
    if name in tr.unidentifiable:
        row["status"] = "unidentifiable (held)"
        return row, None
    if name in tr.conditional:
        row["status"] = f"{tr.status(name)}: absorbs its error (see the combination below)"
        return row, None
    cell = _workflow_cell(*(row[f"{tag}_rel_error"] for tag, res in (("time", tr), ("freq", fr)) if name in res.free))
    row["status"] = _check_text(cell)
    return row, cell


def _round_trip_table(rt: dict) -> Table:
    truth, initial, tr, fr = rt["truth"], rt["initial"], rt["time"], rt["freq"]
    rows, cells = [], [Cell(None, reachable=False, reason=UNPUBLISHED) for _ in IDENT_PARAM_NAMES]
    for name in tr.free + tuple(n for n in fr.free if n not in tr.free) + tr.unidentifiable:
        row, cell = _parameter_row(name, truth, initial, tr, fr)
        rows.append(row)
        if cell is not None:
            cells.append(cell)
    # the combinations the data do determine when y_g is held
    m, yg = tr.value("m_p"), tr.value("y_g")
    for J in ("J_xx", "J_zz"):
        true_c = truth[J] + truth["m_p"] * truth["y_g"] ** 2
        t_c = tr.value(J) + m * yg**2
        f_c = fr.value(J) + fr.value("m_p") * fr.value("y_g") ** 2
        cell = _workflow_cell(relative_error(t_c, true_c), relative_error(f_c, true_c))
        cells.append(cell)
        rows.append({"parameter": f"{J} + m_p y_g^2", "unit": "kg*m**2", "truth": true_c, "initial": None,
                     "time_value": t_c, "time_rel_error": relative_error(t_c, true_c),
                     "freq_value": f_c, "freq_rel_error": relative_error(f_c, true_c),
                     "status": _check_text(cell)})
    worst_t = max(abs(r["time_rel_error"]) for r in rows if r.get("time_rel_error") is not None and r["parameter"] not in tr.conditional)
    worst_f = max(abs(r["freq_rel_error"]) for r in rows if r.get("freq_rel_error") is not None and r["parameter"] not in fr.conditional)
    note = (
        "The paper identifies Table 1 from its measured step responses (Fig. 6) and FRFs (Fig. 8). The rows are a "
        "round-trip check of the workflow on SIMULATED data: truth = bundled stage (Table 1); data = Fig. 6-style "
        f"steps (cart forces <= 0.5 r_s, r_s assumed) with {_NOISE * 1e9:g} nm noise per interferometer beam, seed {_SEED}; "
        f"initial values {100 * _PERTURB:g} % off. Time domain: {tr.nfev} evaluations, worst relative "
        f"error {worst_t:.2g}; frequency domain (closed-loop FRF of Sec. 5.3 simulated): {fr.nfev} evaluations, "
        f"worst {worst_f:.2g} (fit times in identification_fit). y_g is unidentifiable from the stiction model (it enters only as "
        "m_p y_g^2 added to J_xx and J_zz): held at its initial value, so J_xx and J_zz absorb the offset; their "
        "identifiable combinations are listed. J_yy does not enter the linear model"
    )
    cols = ["parameter", "unit", "truth", "initial", "time_value", "time_std", "time_rel_error", "time_error_over_std",
            "freq_value", "freq_std", "freq_rel_error", "freq_error_over_std", "status"]
    return Table.from_cells("identification_round_trip",
                            "Section 4 / Fig. 6 and Sec. 5.3 / Fig. 8: grey-box identification of Table 1; "
                            "rows: the round trip on simulated data",
                            cols, rows, cells, note)


def _fit_table(tr, fr) -> Table:
    rows = [
        {"domain": "time", "n_free": len(tr.free), "evaluations": tr.nfev, "fit_time_s": tr.elapsed_s,
         **{f"nrmse_{k}": v for k, v in tr.nrmse.items()}, "converged": tr.success},
        {"domain": "freq", "n_free": len(fr.free), "evaluations": fr.nfev, "fit_time_s": fr.elapsed_s,
         "nrmse_worst_channel": max(fr.nrmse.values()), "converged": fr.success},
    ]
    cells = [Cell(bool(r["converged"]), workflow=True, reason="the fit did not converge") for r in rows]
    return Table.from_cells("identification_fit", "Identification fit summary (both domains)",
                            ["domain", "n_free", "evaluations", "fit_time_s", "nrmse_y1", "nrmse_y2", "nrmse_theta",
                             "nrmse_worst_channel", "converged"],
                            rows, cells, "supporting table of the round trip, no paper figure: wall-clock times on "
                            "the machine that ran the reproduction")


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[Table]:
    """The identification section: round-trip estimates against the truth (both domains), fit summary, nonlinear rig."""
    rt = round_trip()
    return [_round_trip_table(rt), _fit_table(rt["time"], rt["freq"]), _nonlinear_table()]


def figures(figures_dir: Path) -> list[Path]:
    """Fig. 6 (measured vs fitted step responses) and Fig. 8 (FRF fit) of the round trip as PNGs."""

    rt = round_trip()
    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    out = []
    fig = time_fit_figure(rt["time"], rt["data"].inputs, title="[Pechgraber2025] Fig. 6 workflow: simulated data (coloured), fitted model (grey)")
    p = figures_dir / "pechgraber2025_fig6_identification.png"
    atomic_save_figure(fig, p, dpi=110)
    out.append(p)
    fig = frequency_fit_figure(rt["freq"], title="[Pechgraber2025] Fig. 8 workflow: simulated closed-loop FRF, fitted model (dotted)")
    p = figures_dir / "pechgraber2025_fig8_identification.png"
    atomic_save_figure(fig, p, dpi=110)
    out.append(p)
    return out
