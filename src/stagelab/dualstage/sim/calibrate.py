"""Calibration of the default disturbance magnitudes to [Pechgraber2025]'s reported errors.

The paper reports the *effects* of its disturbances, not their sizes
(section 6.3, Figs. 11-12). This module chooses the magnitudes of the default
disturbance set (:func:`stagelab.dualstage.sim.disturbances.default_disturbances`)
so that the simulation reproduces:

======================  =========================================  ==========================
paper figure            stagelab quantity                          calibrated parameter
======================  =========================================  ==========================
147 nm rms (static)     rms eps_m, holding, measured pose          actuator force noise
7.5 um rms (10 mm/s)    rms eps_m, measurement phase               spindle (orders 1-4) and
12.3 um rms (100 mm/s)  rms eps_m, measurement phase               stepper (50, 200) amplitudes
~1000 um (SD, trend)    max |eps_m| over the traverse, SD mode     cumulative lead error [m/m]
38 um rms (SD, HP)      rms of eps_m high-passed at 0.5 Hz, SD     lead-error harmonics [m]
======================  =========================================  ==========================

(eps_m is Eq. (35) as printed, signed, from the measured positions as in the
paper.) These five figures are therefore **matched by calibration, not
predicted**. Everything else the simulation gives (other velocities, spectra,
eps_m_abs, the step errors of Fig. 10, the undisturbed error budget) is a
prediction of the model with these magnitudes.

Method: the rms responses add in squares (independent sources; checked by the
final full runs). Unit-magnitude runs give the sensitivities; the 2x2 system
for (spindle^2, stepper^2) is solved, then corrected with full runs (secant
steps on the squared rms).

Run ``python -m stagelab.dualstage.sim.calibrate`` (or with ``--check``) to recompute and compare with
the stored values (exit status 1 if they differ by more than ``--rtol``);
``--write`` rewrites :mod:`stagelab.dualstage.sim._calibration` and prints the
stage-file ``[disturbances]`` table.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stagelab.config import load_stage
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim._calibration import CALIBRATED
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.disturbances import default_disturbances
from stagelab.dualstage.sim.result import SimulationResult
from stagelab.dualstage.sim.simulate import load_disturbances, simulate
from stagelab.fileio import atomic_write_text
from stagelab.signals import highpass, rms

__all__ = ["PAPER_TARGETS", "Calibration", "calibrate", "check_stored", "run_case", "toml_table"]

#: [Pechgraber2025] section 6.3 figures the calibration matches [m].
PAPER_TARGETS = {
    "static_rms": 147e-9,
    "moving_rms_10mm_s": 7.5e-6,
    "moving_rms_100mm_s": 12.3e-6,
    "spindle_trend": 1000e-6,
    "spindle_hp_rms": 38e-6,
}

_FIXED = {"interferometer_noise": 1.0e-9, "proximity_noise": 1.0e-6}


@dataclass
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    values : dict
        Magnitudes for :func:`default_disturbances` (SI).
    achieved : dict
        The calibrated figures as simulated with ``values`` (full runs) [m].
    sensitivities : dict
        Unit-magnitude responses used [m per unit].
    seed : int
    """

    values: dict
    achieved: dict
    sensitivities: dict = field(default_factory=dict)
    seed: int = 0


def _phase_rms(run: SimulationResult, key: str = "eps_m") -> float:
    m = run["measuring"].astype(bool)
    return float(rms(run[key][m]))


def run_case(case: str, values: dict, *, stage="pechgraber2025", seed: int = 0, control=None,
             progress: bool = False) -> SimulationResult:
    """Simulate one calibration case and return the run.

    ``case``: ``"static"`` (5 s hold), ``"v10"`` / ``"v100"`` (the 0-0.7 m traverse
    at 10 / 100 mm/s), ``"spindle"`` (spindle drive alone at 10 mm/s).
    """
    dset = default_disturbances({**_FIXED, **values})
    if case == "static":
        return simulate(stage, tr.static(5.0, t_settle=0.2), disturbances=dset, seed=seed, control=control,
                        progress=progress)
    if case in ("v10", "v100"):
        v = 0.01 if case == "v10" else 0.1
        return simulate(stage, tr.traverse(v), disturbances=dset, seed=seed, control=control, progress=progress)
    if case == "spindle":
        return simulate(stage, tr.traverse(0.01), mode="spindle", disturbances=dset, seed=seed, control=control,
                        progress=progress)
    raise ValueError(f"unknown case {case!r}")


def spindle_figures(run: SimulationResult) -> tuple[float, float]:
    """(trend = max |eps_m| over the run, rms of eps_m high-passed at 0.5 Hz in the measurement phase) [m]."""
    e = run["eps_m"]
    fs = 1.0 / float(run.t[1] - run.t[0])
    hp = highpass(e, fs, 0.5)
    m = run["measuring"].astype(bool)
    return float(np.max(np.abs(e))), float(rms(hp[m]))


def calibrate(stage="pechgraber2025", *, seed: int = 0, iterations: int = 2, progress: bool = False,
              log=print) -> Calibration:
    """Calibrate the default disturbance set (see module docstring)."""
    ctl = control_setup(stage)
    T = PAPER_TARGETS
    sens: dict[str, float] = {}
    zero = {"spindle": 0.0, "stepper": 0.0, "frame": 0.0, "actuator_noise": 0.0, "lead_trend": 0.0,
            "lead_harmonics": 0.0}

    def case(c, **vals):
        return run_case(c, {**zero, **vals}, stage=stage, seed=seed, control=ctl, progress=progress)

    # ---- static: actuator force noise
    s_ifm = _phase_rms(case("static"))
    s_act = _phase_rms(case("static", actuator_noise=1.0))
    sens["static_ifm_only"] = s_ifm
    sens["static_per_N_actuator"] = s_act
    act = math.sqrt(max(T["static_rms"] ** 2 - s_ifm**2, 0.0) / max(s_act**2 - s_ifm**2, 1e-30))
    log(f"static: interferometer noise alone {s_ifm * 1e9:.2f} nm, per N actuator noise {s_act * 1e9:.1f} nm "
        f"-> actuator noise {act:.6g} N")
    # ---- moving: spindle and stepper harmonics (squared rms add)
    base, sp, fr = {}, {}, {}
    for c in ("v10", "v100"):
        base[c] = _phase_rms(case(c, actuator_noise=act))
        sp[c] = _phase_rms(case(c, spindle=1.0))
        fr[c] = _phase_rms(case(c, stepper=1.0))
        sens[f"{c}_base"], sens[f"{c}_per_N_spindle"], sens[f"{c}_per_N_stepper"] = base[c], sp[c], fr[c]
        log(f"{c}: base {base[c] * 1e6:.3f} um, per N spindle {sp[c] * 1e6:.2f} um, per N stepper {fr[c] * 1e6:.2f} um")
    A = np.array([[sp["v10"] ** 2, fr["v10"] ** 2], [sp["v100"] ** 2, fr["v100"] ** 2]])
    target = np.array([T["moving_rms_10mm_s"] ** 2, T["moving_rms_100mm_s"] ** 2])
    sq = np.linalg.solve(A, target - np.array([base["v10"] ** 2, base["v100"] ** 2]))
    if np.any(sq <= 0):
        raise RuntimeError(f"the moving figures cannot be matched with positive magnitudes (solution {sq})")
    values = {"actuator_noise": act, "spindle": float(math.sqrt(sq[0])), "stepper": float(math.sqrt(sq[1])),
              "frame": 0.0}
    for it in range(iterations):
        got = np.array([_phase_rms(case(c, **values)) for c in ("v10", "v100")])
        log(f"iteration {it}: spindle {values['spindle']:.6g} N, stepper {values['stepper']:.6g} N -> "
            f"{got[0] * 1e6:.3f} / {got[1] * 1e6:.3f} um")
        sq = sq + np.linalg.solve(A, target - got**2)
        sq = np.maximum(sq, 1e-12)
        values["spindle"], values["stepper"] = float(math.sqrt(sq[0])), float(math.sqrt(sq[1]))
    # ---- spindle drive alone: cumulative lead error (max |eps_m|) and lead harmonics (high-passed rms)
    tr1, hp1 = spindle_figures(case("spindle", lead_trend=1e-3))
    tr0, hp0 = spindle_figures(case("spindle", lead_harmonics=10e-6))
    sens["spindle_trend_per_mm_per_m"], sens["spindle_hp_per_10um"] = tr1, hp0
    lead_trend = 1e-3 * T["spindle_trend"] / tr1
    lead_h = 10e-6 * T["spindle_hp_rms"] / hp0
    values.update({"lead_trend": lead_trend, "lead_harmonics": lead_h})
    for _ in range(iterations):  # trend and harmonics overlap in max |eps_m|: rescale with full runs
        trend, hp = spindle_figures(case("spindle", **values))
        values["lead_trend"] *= T["spindle_trend"] / trend
        values["lead_harmonics"] *= T["spindle_hp_rms"] / hp
    log(f"spindle drive: trend {tr1 * 1e6:.1f} um per 1 mm/m, hp rms {hp0 * 1e6:.2f} um per 10 um "
        f"-> lead trend {lead_trend * 1e3:.6g} mm/m, harmonics {lead_h * 1e6:.2f} um")
    # ---- final full runs
    achieved = {
        "static_rms": _phase_rms(case("static", **values)),
        "moving_rms_10mm_s": _phase_rms(case("v10", **values)),
        "moving_rms_100mm_s": _phase_rms(case("v100", **values)),
    }
    trend, hp = spindle_figures(case("spindle", **values))
    achieved.update({"spindle_trend": trend, "spindle_hp_rms": hp})
    for k, v in achieved.items():
        log(f"  {k}: paper {T[k] * 1e6:.6g} um, stagelab {v * 1e6:.6g} um ({(v / T[k] - 1) * 100:+.1f} %)")
    return Calibration(values={**values, **_FIXED}, achieved=achieved, sensitivities=sens, seed=seed)


def toml_table(values: dict) -> str:
    """The stage file's ``[disturbances]`` table for ``values``."""
    return "\n".join([
        "[disturbances]",
        "# Disturbance magnitudes are NOT in [Pechgraber2025]. These are CALIBRATED so that the simulation",
        "# matches the paper's static 147 nm rms, moving 7.5 um (10 mm/s) and 12.3 um (100 mm/s) rms, and the",
        "# spindle-drive-alone ~1000 um trend / 38 um rms high-passed (python -m stagelab.dualstage.sim.calibrate).",
        "# Those five figures are therefore matched by calibration, not predicted.",
        'source = "calibrated"',
        f'spindle = {{amplitude = "{values["spindle"]:.6g} N", source = "calibrated", note = "forces periodic in the spindle angle, orders 1-4 per rev"}}',
        f'stepper = {{amplitude = "{values["stepper"]:.6g} N", source = "calibrated", note = "stepper torque ripple via the frame, orders 50 and 200 per rev"}}',
        f'frame = {{rms = "{values["frame"]:.6g} N", source = "assumed", note = "broadband frame vibration while the spindle runs (off by default)"}}',
        f'actuator_noise = {{rms = "{values["actuator_noise"]:.6g} N", source = "calibrated", note = "force noise per actuator at 10 kHz"}}',
        f'interferometer_noise = {{rms = "{values["interferometer_noise"] * 1e9:.6g} nm", source = "assumed", note = "per beam at 10 kHz"}}',
        f'proximity_noise = {{rms = "{values["proximity_noise"] * 1e6:.6g} um", source = "assumed"}}',
        f'lead_error = {{trend = "{values["lead_trend"] * 1e3:.6g} mm/m", harmonics = "{values["lead_harmonics"] * 1e6:.6g} um", source = "calibrated", note = "spindle-drive-alone mode: cumulative lead error (trend in y) and periodic lead error"}}',
    ]) + "\n"


def _write_module(values: dict, achieved: dict) -> Path:
    path = Path(__file__).with_name("_calibration.py")
    text = path.read_text()
    head = text.split("CALIBRATED = {")[0]
    body = "CALIBRATED = {\n" + "".join(f"    {k!r}: {v!r},\n" for k, v in values.items()) + "}\n"
    body += "\n#: Figures achieved with these values (seed 0) [m].\nACHIEVED = {\n" + "".join(
        f"    {k!r}: {v!r},\n" for k, v in achieved.items()) + "}\n"
    atomic_write_text(path, head + body)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--check", action="store_true",
                      help="compare a fresh calibration with the stored one, exit 1 if it differs (the default)")
    what.add_argument("--write", action="store_true", help="rewrite _calibration.py and print the TOML table")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rtol", type=float, default=1e-3,
                    help="relative tolerance of the comparison with the stored calibration (default 1e-3)")
    args = ap.parse_args(argv)
    cal = calibrate(seed=args.seed)
    if args.write:
        print(f"wrote {_write_module(cal.values, cal.achieved)}")
        print(toml_table(cal.values))
        return 0
    return 0 if check_stored(cal, rtol=args.rtol) else 1


def check_stored(cal: Calibration, *, rtol: float = 1e-3, log=print) -> bool:
    """Compare a fresh calibration with the stored one (``_calibration.py`` and the stage file's table).

    Returns True when every magnitude agrees to ``rtol`` relative (the stage
    file stores 6 significant digits) and the stage file's entries are
    tagged ``calibrated``.
    """
    ok = True
    stored = load_disturbances(load_stage("pechgraber2025"))
    in_file = {"spindle": stored["spindle"].amplitude, "stepper": stored["stepper"].amplitude,
               "actuator_noise": stored["actuator_noise"].rms}
    log(f"{'magnitude':16s} {'fresh':>14s} {'_calibration':>14s} {'stage file':>14s}  status")
    for k, v in cal.values.items():
        ref = CALIBRATED.get(k)
        f = in_file.get(k)
        good = ref is not None and math.isclose(v, ref, rel_tol=rtol, abs_tol=1e-15)
        if f is not None:
            good = good and math.isclose(v, f, rel_tol=rtol)
        ok = ok and good
        log(f"{k:16s} {v:14.6g} {ref if ref is not None else float('nan'):14.6g} "
            f"{f if f is not None else float('nan'):14.6g}  {'ok' if good else 'DIFFERS'}")
    for name in ("spindle", "stepper", "actuator_noise", "lead_error"):
        if stored[name].source != "calibrated":
            log(f"stage file: disturbances.{name} has source = {stored[name].source!r}, expected 'calibrated'")
            ok = False
    log("stored calibration reproduced" if ok else
        "stored calibration NOT reproduced: run with --write and update the stage file's [disturbances]")
    return ok


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
