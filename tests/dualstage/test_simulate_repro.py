"""Reproduction section of the simulation (slow: runs the sweep)."""

import tomllib
from pathlib import Path

import pytest

from stagelab.reproduce.pechgraber2025 import sim as sec

REF = tomllib.loads((Path(__file__).resolve().parents[1] / "data" / "pechgraber2025_values.toml").read_text(encoding="utf-8"))

#: The calibrated rows and their reference value (tests/data).
CALIBRATED = {
    "static eps_m rms (Sec. 6.3)": REF["sim"]["static_rms_nm"],
    "eps_m rms at 10 mm/s (Fig. 11)": REF["sim"]["moving_rms_10mm_s_um"],
    "eps_m rms at 100 mm/s (Fig. 12)": REF["sim"]["moving_rms_100mm_s_um"],
    "spindle drive alone, high-passed 0.5 Hz rms (Fig. 11)": REF["sim"]["spindle_hp_rms_um"],
    "spindle drive alone, overall error (Fig. 11)": REF["sim"]["spindle_overall_um"],
}


@pytest.mark.slow
def test_sim_reproduction_tables(tmp_path):
    tables = {t.key: t for t in sec.tables(progress=False, figures_dir=tmp_path)}
    rows = {r["figure"]: r for r in tables["sim_figures"].rows}
    for fig, r in rows.items():
        assert r["status"] in ("calibrated", "predicted", "reproduced", "not reproducible"), fig
        if r["status"] == "calibrated":
            assert abs(r["rel_err"]) < 0.02, fig  # matched by calibration (seed 0)
    for fig, ref in CALIBRATED.items():
        assert rows[fig]["status"] == "calibrated" and abs(rows[fig]["stagelab"] / ref - 1) < 0.02, fig
    step = next(r for f, r in rows.items() if f.startswith("max step error / step size, steps 5e-5"))
    assert step["stagelab"] < REF["sim"]["step_error_max_pct"]  # Fig. 10: below 2.5 % of the step
    assert tables["sim_figures"].status.value == "calibrated"
    assert len(tables["sim_velocity_sweep"].rows) == 5
    assert len(sec.figures(tmp_path)) == 3
