"""The identification section of `stagelab reproduce pechgraber2025` (round trip on simulated data)."""

from __future__ import annotations

from stagelab.reproduce import pechgraber2025_identify as sec
from stagelab.reproduce.common import Status


def test_round_trip_section(tmp_path):
    t, fit, nl = sec.tables(progress=False)
    assert t.status is Status.REPRODUCED and "not available" in t.note
    rows = {r["parameter"]: r for r in t.rows}
    assert rows["y_g"]["status"].startswith("unidentifiable")
    for name in ("m_p", "x_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3", "J_xx + m_p y_g^2", "J_zz + m_p y_g^2"):
        assert abs(rows[name]["time_rel_error"]) < 1e-3, name
        assert abs(rows[name]["freq_rel_error"]) < 1e-3, name
    for name in ("m_p", "k1", "k2", "k3", "d1", "d2", "d3"):
        assert abs(rows[name]["time_error_over_std"]) < 4 and abs(rows[name]["freq_error_over_std"]) < 4, name
    assert all(r["converged"] for r in fit.rows)
    paths = sec.figures(tmp_path)
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_section_is_listed():
    from stagelab.reproduce.pechgraber2025 import SECTIONS

    assert "stagelab.reproduce.pechgraber2025_identify" in SECTIONS


def test_nonlinear_rig_table_is_labelled_predicted():
    _, _, nl = sec.tables(progress=False)
    assert nl.status is Status.PREDICTED and "assumed" in nl.note
    rows = {r["parameter"]: r for r in nl.rows}
    assert rows["nrmse theta"]["estimate"] < 0.05
