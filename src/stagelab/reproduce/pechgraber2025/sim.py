"""[Pechgraber2025] reproduction, simulation section: Secs. 6.2-6.3, Figs. 10-12.

Tables:

``sim_figures``
    The paper's figures beside stagelab's. The disturbance magnitudes are
    not in the paper; they are calibrated (:mod:`stagelab.dualstage.sim.calibrate`)
    so that the static 147 nm, the moving 7.5 um (10 mm/s) and 12.3 um
    (100 mm/s), and the spindle-drive ~1000 um and 38 um figures are
    **matched by calibration** (``calibrated``), not predicted. The Fig. 10
    step error is compared with the paper's bound; the spectral statements
    and the ``max |Delta y_m|`` variant are predictions of the model.
``sim_velocity_sweep``
    eps_m over 10-100 mm/s (only the end points are calibrated).
``sim_error_budget``
    The undisturbed error and each calibrated disturbance alone, at 10 and 100 mm/s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from rich.console import Console

from stagelab.config import load_stage
from stagelab.dualstage import load
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim.batch import simulate_batch
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.result import summary
from stagelab.dualstage.sim.simulate import load_disturbances, simulate
from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.pechgraber2025.paper import SIM, TOL
from stagelab.results import Cell, Table, relative_error, within
from stagelab.signals import psd
from stagelab.plots import dualstage as pdp

__all__ = ["tables", "figures", "SWEEP_MM_S"]

#: Velocities of the sweep [mm/s].
SWEEP_MM_S = (10.0, 25.0, 50.0, 75.0, 100.0)

#: What the calibrated rows chose to match the paper.
CALIBRATED = "disturbance magnitudes calibrated to this figure (python -m stagelab.dualstage.sim.calibrate)"

_FIGS: list[Path] = []


def _progress(progress: bool) -> Callable[[str], None]:
    if not progress:
        return lambda msg: None
    c = Console(stderr=True)
    return lambda msg: c.print(f"[dim]pechgraber2025 sim: {msg}[/]")


def _measured_psd(ds):
    m = ds.measuring.values.astype(bool)
    e = ds.eps_m.values[m]
    return psd(e, 1.0 / float(ds.t.values[1] - ds.t.values[0]), nperseg=min(e.size, 2**15))


def _band_fraction(ds, f_hi: float) -> float:
    """Share of the eps_m power below ``f_hi`` [Hz] in the measurement phase [-]."""
    s = _measured_psd(ds)
    i = np.searchsorted(s.f, f_hi)
    return float(s.cas[i] ** 2 / s.cas[-1] ** 2)


def _band_cas(ds, f_lo: float, f_hi: float) -> float:
    """rms contributed by the band [f_lo, f_hi] [m]: sqrt(CAS(f_hi)^2 - CAS(f_lo)^2)."""
    s = _measured_psd(ds)
    lo, hi = np.searchsorted(s.f, f_lo), np.searchsorted(s.f, f_hi)
    return float(np.sqrt(max(s.cas[hi] ** 2 - s.cas[lo] ** 2, 0.0)))


def _simulations(say: Callable[[str], None]) -> dict:
    """Every simulation of the section: static hold, the velocity sweep, spindle alone, steps."""
    doc = load_stage("pechgraber2025")
    st = load(doc)
    ctl = control_setup(st)
    dist = load_disturbances(doc)

    def run(traj, **kw):
        return simulate(st, traj, control=ctl, **kw).to_dataset()

    say("static hold 5 s")
    out = {"run": run, "dist": dist, "static": run(tr.static(5.0, t_settle=0.2), disturbances=dist)}
    say(f"traverses {', '.join(f'{v:g}' for v in SWEEP_MM_S)} mm/s (one batch)")
    sweep = simulate_batch(st, [tr.traverse(v * 1e-3) for v in SWEEP_MM_S], control=ctl, disturbances=dist)
    out["runs"] = {v: r.to_dataset() for v, r in zip(SWEEP_MM_S, sweep)}
    say("spindle drive alone 10 mm/s")
    out["spindle"] = run(tr.traverse(0.01), mode="spindle", disturbances=dist)
    say("steps (Fig. 10)")
    out["steps"] = run(tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=5e-5), disturbances=dist)
    out["steps_big"] = run(tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=1e-4), disturbances=dist)
    return out


def _row(fig: str, paper, value: float, unit: str, cell: Cell, note: str = "") -> tuple[dict, Cell]:
    return ({"figure": fig, "paper": paper, "stagelab": value, "unit": unit, "rel_err": relative_error(value, paper),
             "status": cell.status.value, "note": note}, cell)


def _calibrated(value: float, paper: float) -> Cell:
    tol = TOL["calibrated"]
    return Cell(within(value, paper, tol), calibrated_by=CALIBRATED, reason=f"calibration missed by more than {tol:.0%}")


def _figures_table(sims: dict) -> Table:
    runs = sims["runs"]
    s_static, s10, s100, s_sd, s_steps, s_big = (summary(d) for d in (
        sims["static"], runs[10.0], runs[100.0], sims["spindle"], sims["steps"], sims["steps_big"]))
    pred = Cell(predicted=True)
    bound = SIM["step_error_max_pct"]
    step_pct = s_steps["step_error_rel_max"] * 100
    mode_hz = SIM["mode_at_higher_speeds_hz"]
    items = [
        _row("static eps_m rms (Sec. 6.3)", SIM["static_rms_nm"], s_static["eps_m_rms"] * 1e9, "nm",
             _calibrated(s_static["eps_m_rms"] * 1e9, SIM["static_rms_nm"]), "actuator force noise calibrated to it"),
        _row("eps_m rms at 10 mm/s (Fig. 11)", SIM["moving_rms_10mm_s_um"], s10["eps_m_rms"] * 1e6, "um",
             _calibrated(s10["eps_m_rms"] * 1e6, SIM["moving_rms_10mm_s_um"]),
             "spindle-harmonic and stepper-ripple magnitudes calibrated to 7.5 and 12.3 um (frame vibration off)"),
        _row("eps_m rms at 100 mm/s (Fig. 12)", SIM["moving_rms_100mm_s_um"], s100["eps_m_rms"] * 1e6, "um",
             _calibrated(s100["eps_m_rms"] * 1e6, SIM["moving_rms_100mm_s_um"]), "see above"),
        _row("spindle drive alone, high-passed 0.5 Hz rms (Fig. 11)", SIM["spindle_hp_rms_um"], s_sd["hp_rms"] * 1e6, "um",
             _calibrated(s_sd["hp_rms"] * 1e6, SIM["spindle_hp_rms_um"]), "lead-error harmonics calibrated"),
        _row("spindle drive alone, overall error (Fig. 11)", SIM["spindle_overall_um"], s_sd["trend"] * 1e6, "um",
             _calibrated(s_sd["trend"] * 1e6, SIM["spindle_overall_um"]),
             "cumulative lead error calibrated (a trend in y); the paper says 'approximately 1000 um'"),
        _row("SD worse than DS by a factor (Sec. 6.3: 'over 5')", SIM["spindle_hp_rms_um"] / SIM["moving_rms_10mm_s_um"],
             s_sd["hp_rms"] / s10["eps_m_rms"], "-",
             _calibrated(s_sd["hp_rms"] / s10["eps_m_rms"], SIM["spindle_hp_rms_um"] / SIM["moving_rms_10mm_s_um"]),
             "ratio of two calibrated figures"),
        _row("max step error / step size, steps 5e-5 m sqrt(kg) (Fig. 10: < 2.5 %)", bound, step_pct, "%",
             Cell(step_pct < bound, reason=f"not below the paper's {bound:g} %"),
             "step size assumed (Fig. 10 does not print it; ~30 um on y1), model-based feed-forward of the "
             "main-diagonal decoupled plant, calibrated disturbances on; compared with the paper's bound"),
        _row("max step error / step size, steps 1e-4 m sqrt(kg)", bound, s_big["step_error_rel_max"] * 100, "%", pred,
             "the carts break away: the flexure force k1 |y - yc| reaches 2.4-2.6 N, above r_c = 2 N and at "
             "r_s = 2.5 N (both assumed), the carts slide ~35 um and the stiction model behind the decoupling no "
             "longer holds; no saturation (12.8 N of 40 N); linear stiction model 0.51 % at both sizes; with r_c, "
             "r_s doubled 1.87 % (docs/errata.md, Simulation, erratum 5); a step twice the assumed one: a prediction"),
        _row("share of eps_m power below 60 Hz, 10 mm/s (Fig. 12: 'main contributors')", None,
             _band_fraction(runs[10.0], SIM["low_frequency_contributors_hz"]) * 100, "%", pred, "the paper gives no number"),
        _row("share of eps_m power below 60 Hz, 100 mm/s", None,
             _band_fraction(runs[100.0], SIM["low_frequency_contributors_hz"]) * 100, "%", pred, ""),
        _row("240 Hz mode visible at higher speeds (Fig. 12): eps_m rms in 200-300 Hz at 100 mm/s", None,
             _band_cas(runs[100.0], mode_hz - 40.0, mode_hz + 60.0) * 1e6, "um",
             Cell(None, reachable=False, reason="the paper gives neither the mode's shape nor what excites it near 240 Hz"),
             f"10 mm/s: {_band_cas(runs[10.0], mode_hz - 40.0, mode_hz + 60.0) * 1e6:.3g} um; the calibrated set has no "
             "source near 240 Hz at 100 mm/s (spindle orders 1-4: 10-40 Hz, stepper 50/200 per rev: 500/2000 Hz), and "
             "the mode's shape is assumed"),
        _row("max_x |Delta y_m| rms at 10 mm/s (Eq. (35) with abs)", None, s10["eps_m_abs_rms"] * 1e6, "um", pred,
             "the paper prints the signed max; see docs/errata.md"),
        _row("max_x |Delta y_m| rms at 100 mm/s", None, s100["eps_m_abs_rms"] * 1e6, "um", pred, ""),
    ]
    rows, cells = zip(*items)
    return Table.from_cells(
        "sim_figures", "Measurement errors of Secs. 6.2-6.3 (Figs. 10-12): paper vs simulation",
        ["figure", "paper", "stagelab", "unit", "rel_err", "status"],
        list(rows),
        cells,
        "the disturbance magnitudes are not in the paper: the 'calibrated' rows are matched by calibration "
        "(python -m stagelab.dualstage.sim.calibrate), not predicted; 'predicted' rows follow from the model with "
        "those magnitudes. eps_m from the measured pose (as the paper), Eq. (35) as printed",
    )


def _sweep_table(runs: dict) -> Table:
    paper = {10.0: SIM["moving_rms_10mm_s_um"], 100.0: SIM["moving_rms_100mm_s_um"]}
    rows, cells = [], []
    for v in SWEEP_MM_S:
        s = summary(runs[v])
        cell = _calibrated(s["eps_m_rms"] * 1e6, paper[v]) if v in paper else Cell(predicted=True)
        cells.append(cell)
        rows.append({"velocity_mm_s": v, "eps_m_rms_um": s["eps_m_rms"] * 1e6,
                     "eps_m_abs_rms_um": s["eps_m_abs_rms"] * 1e6, "peak_error_um": s["peak_abs"] * 1e6,
                     "paper_um": paper.get(v), "status": cell.status.value, "wall_s": s["wall_s"]})
    return Table.from_cells(
        "sim_velocity_sweep", "eps_m rms over the measurement phase vs velocity (Fig. 12, 0-0.7 m traverse)",
        ["velocity_mm_s", "eps_m_rms_um", "eps_m_abs_rms_um", "peak_error_um", "paper_um", "status"],
        rows, cells,
        "10 and 100 mm/s are the calibration points; the intermediate velocities are predictions",
    )


def _budget_table(sims: dict, say: Callable[[str], None]) -> Table:
    run, dist = sims["run"], sims["dist"]
    rows = []
    for v in (10.0, 100.0):
        say(f"error budget {v:g} mm/s")
        traj = tr.traverse(v * 1e-3)
        active = [d.name for d in dist.items if d.name != "lead_error"
                  and any(float(getattr(d, k, 0.0) or 0.0) > 0 for k in ("amplitude", "rms"))]
        entries = [("none (undisturbed)", False)] + [(n, dist.only(n)) for n in active]
        for name, d in entries:
            s = summary(run(traj, disturbances=d))
            rows.append({"velocity_mm_s": v, "disturbance": name,
                         "source": "-" if d is False else dist[name].source,
                         "eps_m_rms_um": s["eps_m_rms"] * 1e6, "eps_m_abs_rms_um": s["eps_m_abs_rms"] * 1e6,
                         "eps_m_true_rms_um": s["eps_m_true_rms"] * 1e6})
    return Table.from_cells(
        "sim_error_budget", "Error budget of the traverse: undisturbed, and each disturbance alone",
        ["velocity_mm_s", "disturbance", "source", "eps_m_rms_um", "eps_m_abs_rms_um", "eps_m_true_rms_um"],
        rows,
        [Cell(predicted=True)] * len(rows),
        "undisturbed: friction (dynamic LuGre, assumed parameters), the regime cross-fade (T = 1 s, Sec. 6.3) "
        "and the 240 Hz mode (assumed shape) only; the contributions add roughly in squares",
    )


def _write_figures(sims: dict, figures_dir: Path) -> None:

    runs = sims["runs"]
    d = Path(figures_dir)
    d.mkdir(parents=True, exist_ok=True)
    for name, fig in (("pechgraber2025_fig10_steps.png", pdp.steps_figure(sims["steps"])),
                      ("pechgraber2025_fig11_traverse.png", pdp.traverse_figure(runs[10.0], spindle=sims["spindle"])),
                      ("pechgraber2025_fig12_spectra.png", pdp.spectra_figure([runs[v] for v in SWEEP_MM_S]))):
        atomic_save_figure(fig, d / name, dpi=110)
        _FIGS.append(d / name)


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[Table]:
    """Run the simulations and return the three tables (figures into ``figures_dir``)."""
    say = _progress(progress)
    sims = _simulations(say)
    out = [_figures_table(sims), _sweep_table(sims["runs"]), _budget_table(sims, say)]
    _FIGS.clear()
    if figures_dir is not None:
        _write_figures(sims, figures_dir)
    return out


def figures(figures_dir: Path) -> list[Path]:
    """Figures written by the last :func:`tables` call with a ``figures_dir``."""
    if not _FIGS:
        tables(progress=False, figures_dir=figures_dir)
    return list(_FIGS)
