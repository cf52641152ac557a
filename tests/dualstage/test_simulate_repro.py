"""Reproduction section of the simulation (slow: runs the sweep)."""

import pytest


@pytest.mark.slow
def test_sim_reproduction_tables(tmp_path):
    from stagelab.reproduce import pechgraber2025_sim as sec

    tables = {t.key: t for t in sec.tables(progress=False, figures_dir=tmp_path)}
    rows = {r["figure"]: r for r in tables["sim_figures"].rows}
    for fig, r in rows.items():
        assert r["status"] in ("calibrated", "predicted", "not reproducible"), fig
        if r["status"] == "calibrated":
            assert abs(r["rel_err"]) < 0.02, fig  # matched by calibration (seed 0)
    assert len(tables["sim_velocity_sweep"].rows) == 5
    assert len(sec.figures(tmp_path)) == 3
