"""[Pechgraber2025] reproduction, simulation section (issue 6): sections 6.2-6.3, Figs. 10-12.

Tables:

``sim_figures``
    The paper's figures beside stagelab's, each labelled. The disturbance
    magnitudes are not in the paper; they are calibrated
    (:mod:`stagelab.dualstage.sim.calibrate`) so that the static 147 nm, the moving
    7.5 um (10 mm/s) and 12.3 um (100 mm/s), and the spindle-drive ~1000 um and
    38 um figures are **matched by calibration** (``calibrated``), not
    predicted. The Fig. 10 step error, the spectral statements and the
    ``max |Delta y_m|`` variant are predictions of the model (``predicted``).
``sim_velocity_sweep``
    eps_m over 10-100 mm/s (only the end points are calibrated).
``sim_error_budget``
    The undisturbed error and each calibrated disturbance alone, at 10 and 100 mm/s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stagelab.fileio import atomic_save_figure
from stagelab.reproduce.common import ReproTable, Status, relative_error

__all__ = ["tables", "figures", "SWEEP_MM_S"]

#: Velocities of the sweep [mm/s].
SWEEP_MM_S = (10.0, 25.0, 50.0, 75.0, 100.0)

_FIGS: list[Path] = []


def _progress(progress):
    if not progress:
        return lambda msg: None
    from rich.console import Console

    c = Console(stderr=True)
    return lambda msg: c.print(f"[dim]pechgraber2025 sim: {msg}[/]")


def _band_fraction(ds, f_hi: float) -> float:
    from stagelab.signals import psd

    m = ds.measuring.values.astype(bool)
    e = ds.eps_m.values[m]
    s = psd(e, 1.0 / float(ds.t.values[1] - ds.t.values[0]), nperseg=min(e.size, 2**15))
    i = np.searchsorted(s.f, f_hi)
    return float(s.cas[i] ** 2 / s.cas[-1] ** 2)


def _band_cas(ds, f_lo: float, f_hi: float) -> float:
    """rms contributed by the band [f_lo, f_hi] [m]: sqrt(CAS(f_hi)^2 - CAS(f_lo)^2)."""
    from stagelab.signals import psd

    m = ds.measuring.values.astype(bool)
    e = ds.eps_m.values[m]
    s = psd(e, 1.0 / float(ds.t.values[1] - ds.t.values[0]), nperseg=min(e.size, 2**15))
    lo, hi = np.searchsorted(s.f, f_lo), np.searchsorted(s.f, f_hi)
    return float(np.sqrt(max(s.cas[hi] ** 2 - s.cas[lo] ** 2, 0.0)))


def tables(progress: bool = True, figures_dir: Path | None = None) -> list[ReproTable]:
    """Run the simulations and return the three tables (figures into ``figures_dir``)."""
    from stagelab.dualstage.sim import trajectories as tr
    from stagelab.dualstage.sim.calibrate import PAPER_TARGETS
    from stagelab.dualstage.params import DualStage
    from stagelab.dualstage.sim.simulate import control_setup, load_disturbances, simulate, summary
    from stagelab.config import load_stage

    say = _progress(progress)
    doc = load_stage("pechgraber2025")
    st = DualStage.from_document(doc)
    ctl = control_setup(st)
    dist = load_disturbances(doc)

    def run(traj, **kw):
        return simulate(st, traj, control=ctl, **kw)

    say("static hold 5 s")
    ds_static = run(tr.static(5.0, t_settle=0.2), disturbances=dist)
    runs = {}
    for v in SWEEP_MM_S:
        say(f"traverse {v:g} mm/s")
        runs[v] = run(tr.traverse(v * 1e-3), disturbances=dist)
    say("spindle drive alone 10 mm/s")
    ds_sd = run(tr.traverse(0.01), mode="spindle", disturbances=dist)
    say("steps (Fig. 10)")
    ds_steps = run(tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=5e-5), disturbances=dist)
    ds_steps_big = run(tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=1e-4), disturbances=dist)
    s_static, s10, s100, s_sd, s_steps, s_big = (summary(d) for d in (ds_static, runs[10.0], runs[100.0], ds_sd,
                                                                      ds_steps, ds_steps_big))

    def row(fig, paper, value, unit, status, note=""):
        return {"figure": fig, "paper": paper, "stagelab": value, "unit": unit,
                "rel_err": relative_error(value, paper), "status": status, "note": note}

    cal, pred = Status.CALIBRATED.value, Status.PREDICTED.value
    frac10 = _band_fraction(runs[10.0], 60.0)
    frac100 = _band_fraction(runs[100.0], 60.0)
    rows = [
        row("static eps_m rms (Sec. 6.3)", PAPER_TARGETS["static_rms"] * 1e9, s_static["eps_m_rms"] * 1e9, "nm", cal,
            "actuator force noise calibrated to it"),
        row("eps_m rms at 10 mm/s (Fig. 11)", 7.5, s10["eps_m_rms"] * 1e6, "um", cal,
            "spindle-harmonic and stepper-ripple magnitudes calibrated to 7.5 and 12.3 um (frame vibration off)"),
        row("eps_m rms at 100 mm/s (Fig. 12)", 12.3, s100["eps_m_rms"] * 1e6, "um", cal, "see above"),
        row("spindle drive alone, high-passed 0.5 Hz rms (Fig. 11)", 38.0, s_sd["hp_rms"] * 1e6, "um", cal,
            "lead-error harmonics calibrated"),
        row("spindle drive alone, overall error (Fig. 11)", 1000.0, s_sd["trend"] * 1e6, "um", cal,
            "cumulative lead error calibrated (a trend in y); the paper says 'approximately 1000 um'"),
        row("SD worse than DS by a factor (Sec. 6.3: 'over 5')", 38.0 / 7.5, s_sd["hp_rms"] / s10["eps_m_rms"], "-", cal,
            "ratio of two calibrated figures"),
        row("max step error / step size, steps 5e-5 m sqrt(kg) (Fig. 10: < 2.5 %)", 2.5,
            s_steps["step_error_rel_max"] * 100, "%", pred,
            "step size assumed (Fig. 10 does not print it; ~30 um on y1), model-based feed-forward of the "
            "main-diagonal decoupled plant, calibrated disturbances on"),
        row("max step error / step size, steps 1e-4 m sqrt(kg)", 2.5, s_big["step_error_rel_max"] * 100, "%", pred,
            "the carts break away: the flexure force k1 |y - yc| reaches 2.4-2.6 N, above r_c = 2 N and at "
            "r_s = 2.5 N (both assumed), the carts slide ~35 um and the stiction model behind the decoupling no "
            "longer holds; no saturation (12.8 N of 40 N); linear stiction model 0.51 % at both sizes; with r_c, "
            "r_s doubled 1.87 % (docs/errata.md, Simulation item 5)"),
        row("share of eps_m power below 60 Hz, 10 mm/s (Fig. 12: 'main contributors')", None, frac10 * 100, "%", pred,
            "the paper gives no number"),
        row("share of eps_m power below 60 Hz, 100 mm/s", None, frac100 * 100, "%", pred, ""),
        row("240 Hz mode visible at higher speeds (Fig. 12): eps_m rms in 200-300 Hz at 100 mm/s", None,
            _band_cas(runs[100.0], 200.0, 300.0) * 1e6, "um", Status.NOT_REPRODUCIBLE.value,
            f"10 mm/s: {_band_cas(runs[10.0], 200.0, 300.0) * 1e6:.3g} um; the calibrated set has no source near 240 Hz "
            "at 100 mm/s (spindle orders 1-4: 10-40 Hz, stepper 50/200 per rev: 500/2000 Hz), and the mode's shape "
            "is assumed"),
        row("max_x |Delta y_m| rms at 10 mm/s (Eq. (35) with abs)", None, s10["eps_m_abs_rms"] * 1e6, "um", pred,
            "the paper prints the signed max; see docs/errata.md"),
        row("max_x |Delta y_m| rms at 100 mm/s", None, s100["eps_m_abs_rms"] * 1e6, "um", pred, ""),
    ]
    t1 = ReproTable(
        key="sim_figures",
        title="Measurement errors of Secs. 6.2-6.3 (Figs. 10-12): paper vs simulation",
        columns=["figure", "paper", "stagelab", "unit", "rel_err", "status"],
        rows=rows,
        status=Status.CALIBRATED,
        note=("the disturbance magnitudes are not in the paper: the five 'calibrated' rows are matched by "
              "calibration (python -m stagelab.dualstage.sim.calibrate), not predicted; 'predicted' rows follow from "
              "the model with those magnitudes. eps_m from the measured pose (as the paper), Eq. (35) as printed."),
    )
    srows = []
    for v in SWEEP_MM_S:
        s = summary(runs[v])
        srows.append({"velocity_mm_s": v, "eps_m_rms_um": s["eps_m_rms"] * 1e6,
                      "eps_m_abs_rms_um": s["eps_m_abs_rms"] * 1e6, "peak_error_um": s["peak_abs"] * 1e6,
                      "paper_um": {10.0: 7.5, 100.0: 12.3}.get(v),
                      "status": cal if v in (10.0, 100.0) else pred, "wall_s": s["wall_s"]})
    t2 = ReproTable(
        key="sim_velocity_sweep",
        title="eps_m rms over the measurement phase vs velocity (Fig. 12, 0-0.7 m traverse)",
        columns=["velocity_mm_s", "eps_m_rms_um", "eps_m_abs_rms_um", "peak_error_um", "paper_um", "status"],
        rows=srows,
        status=Status.PREDICTED,
        note="10 and 100 mm/s are the calibration points; the intermediate velocities are predictions",
    )
    # ---- error budget: undisturbed, then each calibrated disturbance alone
    brows = []
    for v in (10.0, 100.0):
        say(f"error budget {v:g} mm/s")
        traj = tr.traverse(v * 1e-3)
        active = [d.name for d in dist.items if d.name != "lead_error"
                  and any(float(getattr(d, k, 0.0) or 0.0) > 0 for k in ("amplitude", "rms"))]
        entries = [("none (undisturbed)", False)] + [(n, dist.only(n)) for n in active]
        for name, d in entries:
            s = summary(run(traj, disturbances=d))
            brows.append({"velocity_mm_s": v, "disturbance": name,
                          "source": "-" if d is False else dist[name].source,
                          "eps_m_rms_um": s["eps_m_rms"] * 1e6, "eps_m_abs_rms_um": s["eps_m_abs_rms"] * 1e6,
                          "eps_m_true_rms_um": s["eps_m_true_rms"] * 1e6})
    t3 = ReproTable(
        key="sim_error_budget",
        title="Error budget of the traverse: undisturbed, and each disturbance alone",
        columns=["velocity_mm_s", "disturbance", "source", "eps_m_rms_um", "eps_m_abs_rms_um", "eps_m_true_rms_um"],
        rows=brows,
        status=Status.PREDICTED,
        note=("undisturbed: friction (dynamic LuGre, assumed parameters), the regime cross-fade (T = 1 s, Sec. 6.3) "
              "and the 240 Hz mode (assumed shape) only; the contributions add roughly in squares"),
    )
    _FIGS.clear()
    if figures_dir is not None:
        from stagelab.plots import dualstage as pdp  # matplotlib only when figures are asked for

        d = Path(figures_dir)
        d.mkdir(parents=True, exist_ok=True)
        for name, fig in (("pechgraber2025_fig10_steps.png", pdp.steps_figure(ds_steps)),
                          ("pechgraber2025_fig11_traverse.png", pdp.traverse_figure(runs[10.0], spindle=ds_sd)),
                          ("pechgraber2025_fig12_spectra.png", pdp.spectra_figure([runs[v] for v in SWEEP_MM_S]))):
            atomic_save_figure(fig, d / name, dpi=110)
            _FIGS.append(d / name)
    return [t1, t2, t3]


def figures(figures_dir: Path) -> list[Path]:
    """Figures written by the last :func:`tables` call with a ``figures_dir``."""
    if not _FIGS:
        tables(progress=False, figures_dir=figures_dir)
    return list(_FIGS)
