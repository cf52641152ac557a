"""The [Cho2022] transcription used by the reproduction: every value, tolerance and note, once.

Values as printed in Cho, Kwon, Kim, Appl. Sci. 2022, 12, 657 (urad, ms, as
the tables give them). Tolerances follow the printed digits. Cells judged
misprints carry the value stagelab compares with and the reason (also in
docs/errata.md). The tests compare this module with their own copy,
``tests/data/cho2022_tables.toml``.
"""

from __future__ import annotations

__all__ = ["PAPER", "STUDY", "PA_VALUES", "MISPRINTS", "TOL", "HELD_ACCELERATION", "XSTAGE_SCENARIO", "NUMERICS_NOTE"]

#: CM, CS (and CS = CM) values of Tables 7-10 [fraction of the width].
STUDY = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)

#: PA values of Tables 9-10 [m].
PA_VALUES = (0.0, 5e-6, 10e-6, 15e-6, 20e-6)

#: The paper's numbers (urad, ms, um), as printed.
PAPER = {
    # Table 3: yaw vs FO, No.4 platform [urad]; FEM (ANSYS) and Eq. (10) columns
    "table3": {"fo": (0.0, 0.2, 0.4, 0.6, 0.8), "fem": (0.0, 0.0, 2.9, 5.7, 6.7), "eq10": (0.0, 1.5, 3.0, 4.4, 6.0)},
    # Table 4: converged yaw vs friction coefficient, No.4, FO 80 % [urad]
    "table4": {"mu": (0.002, 0.01, 0.02, 0.03, 0.2), "yaw": (5.93, 5.94, 5.96, 5.98, 6.17)},
    # Table 5: settling time vs damping coefficient [N s/mm -> ms]
    "table5": {"damping_Nspmm": (0.01, 0.1, 10.0, 100.0), "settling": (32.02, 32.02, 31.92, 31.87)},
    # Table 7: converged yaw, rows CM 0..100 %, columns CS 0..100 % [urad]
    "table7": (
        (5.96, 5.38, 4.19, 2.39, 0.0012, -2.83),
        (5.96, 5.38, 4.19, 2.40, 0.0018, -3.01),
        (5.96, 5.38, 4.19, 2.40, 0.0021, -2.98),
        (5.96, 5.38, 4.19, 2.40, 0.0020, -2.94),
        (5.96, 5.38, 4.19, 2.40, 0.0020, -2.94),
        (-6.02, 5.40, 4.20, 2.40, 0.0020, -2.94),
    ),
    # Table 8: settling time, rows CM 0..100 %, columns CS 0..100 % [ms]
    "table8": (
        (33, 42, 58, 77, 54, 162),
        (36, 40, 47, 59, 42, 127),
        (46, 42, 44, 47, 28, 98),
        (61, 52, 47, 43, 25, 74),
        (83, 70, 58, 47, 22, 60),
        (105, 95, 76, 59, 23, 56),
    ),
    # Table 9: converged yaw, rows CS (= CM; the printed row header "CM" means CS) 0..100 %,
    # columns PA 0..20 um [urad]
    "table9": (
        (5.96, 26.4, 46.9, 67.4, 87.8),  # CS = CM 0 % (printed as "CM 0 %")
        (5.38, 21.8, 38.2, 54.6, 71.1),  # CS = CM 20 %
        (4.19, 16.5, 28.8, 41.1, 53.4),  # CS = CM 40 %
        (2.40, 10.6, 18.7, 26.9, 35.1),  # CS = CM 60 %
        (0.002, 4.04, 8.08, 12.1, 16.2),  # CS = CM 80 %
        (2.92, 2.96, 3.00, 3.04, 3.08),  # CS = CM 100 %
    ),
    # Table 10: settling time, rows CS (= CM) 0..100 %, columns PA 0..20 um [ms]
    "table10": (
        (33, 39, 41, 43, 46),
        (40, 48, 52, 56, 53),
        (44, 52, 59, 62, 65),
        (43, 53, 60, 62, 69),
        (22, 53, 63, 63, 63),
        (56, 56, 56, 56, 56),
    ),
    # Table 11: the improved x stage
    "table11": {"length_mm": 370, "width_mm": 895, "l_w": 0.41, "balancing_weight_kg": 17.8, "fo_pct": 80,
                "yaw_error_um": 0.67},
    # Fig. 12 text (Section 3.1): settling at FO 80 % "about 33 ms"
    "fig12": {"settling_ms": 33.0},
}

#: Cells judged misprints: (table, cm, cs) -> (value stagelab compares with, reason).
MISPRINTS = {
    ("table7", 1.0, 0.0): (6.02, "sign misprint: CM 100 % / CS 0 % is printed -6.02, every model gives about +6.0 (errata)"),
}

#: Tolerances: (relative, absolute) for yaw tables [-, urad], relative for settling tables [-].
TOL = {
    "table3": (0.03, 0.05),  # 2 printed digits
    "table4": (0.01, 0.0),
    "table5": 0.10,
    "table7": (0.05, 0.1),
    "table8": 0.10,
    "table9": (0.05, 0.1),
    "table10": 0.05,
    "table10_loose": 0.15,  # only quoted in the note
    "fig12": 0.10,
    "fig23_ratio": (0.3, 0.7),  # "half the magnitude": each ratio between 0.3 and 0.7
}

#: Settling window with the acceleration held [s] (Tables 8, 10 have settling times up to 162 ms).
HELD_ACCELERATION = 0.4

#: What ``numerics="cho2022"`` chooses to match the paper (the calibration of Tables 5, 8, 10).
NUMERICS_NOTE = "numerics='cho2022' (implicit Euler 40 us, damping read as N s/m) chosen to match the paper's settling times"

#: The x-stage scenario of the Table 11 analysis (assumptions, :mod:`stagelab.reproduce.cho2022.design`).
XSTAGE_SCENARIO = {
    "stroke_m": (-0.15, 0.15),
    "cm_span": 0.11,
    "pa_m": 10e-6,
    "budget_kg": 80.0,
    "region_y_m": (0.2, 0.4475),
    "guides": (("HSR35L", "HSR30L"), ("HSR20L", "simply_supported")),
}
