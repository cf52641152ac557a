"""The [Pechgraber2025] transcription used by the reproduction: every value and tolerance, once.

Values as printed in Pechgraber, Csencsics, Schitter, Precision Engineering 96
(2025) 160-169. The printed matrices of Eqs. (23)-(25) are transcribed in
:func:`stagelab.dualstage.model.linear.paper_matrices` (the model needs them),
the calibration targets of Sec. 6.3 in SI units in
:data:`stagelab.dualstage.sim.calibrate.PAPER_TARGETS`. The tests compare
this module with their own copy, ``tests/data/pechgraber2025_values.toml``.
"""

from __future__ import annotations

__all__ = ["CONTROL", "TABLE1_CONTROLLER", "SIM", "TOL"]

#: Secs. 5.3 and 6.1: the control design [Hz].
CONTROL = {
    "crossover_hz": 80.0,  # Sec. 6.1, f_c
    "sampling_rate_hz": 10000.0,  # Sec. 6.1
    "structural_modes_hz": 240.0,  # Sec. 6.1 ("beyond 240 Hz")
    "structural_modes_fig8_hz": 150.0,  # Sec. 5.3 ("beyond 150 Hz")
    "coupling_below_diagonal_hz": 200.0,  # Sec. 5.3 ("up to approximately 200 Hz")
}

#: Table 1: the PID of every decoupled channel (kp [N/m per sqrt(kg)], ki, kd, Tt [s]).
TABLE1_CONTROLLER = {"kp": 5.6e4, "ki": 1.76e6, "kd": 4.45e2, "tt_s": 4.97e-4}

#: Secs. 6.2-6.3 (Figs. 10-12): measurement errors as printed.
SIM = {
    "static_rms_nm": 147.0,
    "moving_rms_10mm_s_um": 7.5,
    "moving_rms_100mm_s_um": 12.3,
    "spindle_hp_rms_um": 38.0,
    "spindle_overall_um": 1000.0,
    "step_error_max_pct": 2.5,  # Fig. 10: "less than 2.5 % of the position end-value"
    "low_frequency_contributors_hz": 60.0,
    "mode_at_higher_speeds_hz": 240.0,
}

#: Tolerances: crossover (relative), calibrated figures (relative), model matrices (relative, absolute),
#: identification round trip (relative error of an identifiable parameter).
TOL = {
    "crossover": 0.15,
    "calibrated": 0.02,
    "matrix": (1e-9, 1e-12),
    "round_trip": 1e-3,
    "mass_lines": 1e-9,
}
