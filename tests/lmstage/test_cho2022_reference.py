"""Reference tests against the tables of [Cho2022] (values as printed in the paper).

Tolerances follow the issue: Table 3 within 3 %, Table 4 within 1 %, Table 7
within 5 % or 0.1 urad, Tables 5 and 8 (numerics="cho2022") within 10 %.
Cells that cannot be reached are documented in docs/errata.md and tested
against stagelab's own value with the reason.
"""

import math

import pytest

from stagelab.reproduce import cho2022 as R


@pytest.fixture(scope="module")
def tables():
    return {"table3": R.table3(), "table4": R.table4(), "table5": R.table5(), "table7": R.table7(), "table8": R.table8()}


def test_cho2022_table3_fo_sweep(tables):
    for row in tables["table3"].rows:
        if row["fo"] == 0.0:
            assert abs(row["cho2022"]) < 0.05  # paper 0.0; the -mu m g drift of y_p gives 0.015 urad
            assert abs(row["newton_euler"]) < 1e-9
            continue
        assert row["cho2022"] == pytest.approx(row["paper"], rel=0.03), row


def test_cho2022_table4_friction_sweep(tables):
    for row in tables["table4"].rows:
        assert row["cho2022"] == pytest.approx(row["paper"], rel=0.01), row


# CM 20 % / CS 100 %: the yaw at t = 0.1 s still carries the undecayed vibration
# (settling 137 ms > 100 ms), so the cell is the phase of an oscillation; stagelab
# gives -3.17 urad against the printed -3.01 (5.3 %, 0.16 urad). docs/errata.md.
UNREACHED_T7 = {(0.2, 1.0): -3.17}


def test_cho2022_table7_cm_cs_grid(tables):
    for row in tables["table7"].rows:
        key = (row["cm"], row["cs"])
        value = row["cho2022"]
        if key in UNREACHED_T7:
            assert value == pytest.approx(UNREACHED_T7[key], abs=0.02), row
            continue
        target = row["compared_with"]
        assert abs(value - target) <= max(0.05 * abs(target), 0.1), row


def test_cho2022_table7_cell_cm100_cs0_misprint(tables):
    """Printed -6.02; every model gives about +6.0 (the row's neighbours are all positive)."""
    (row,) = [r for r in tables["table7"].rows if r["cm"] == 1.0 and r["cs"] == 0.0]
    assert row["paper"] == -6.02
    assert row["cho2022"] == pytest.approx(6.02, rel=0.05)
    assert row["cho2022"] == pytest.approx(6.108, abs=0.01)


def test_cho2022_table7_barely_depends_on_cm(tables):
    """Eq. (10) about the pole: CM only enters through the inertia (DESIGN.md)."""
    rows = [r for r in tables["table7"].rows if r["cs"] == 0.4]
    values = [r["cho2022"] for r in rows]
    assert max(values) - min(values) < 0.02
    ne = {r["cm"]: r["newton_euler"] for r in rows}
    assert abs(ne[0.8]) < 1e-6 * abs(ne[0.0])  # newton-euler: zero yaw at CM = FO


def test_cho2022_table5_damping_settling(tables):
    for row in tables["table5"].rows:
        assert row["cho2022"] == pytest.approx(row["paper"], rel=0.10), row


def test_cho2022_table8_settling_grid(tables):
    for row in tables["table8"].rows:
        if row["cs"] == 0.8:
            # no transient in the literal model: the yaw never leaves the band (errata)
            assert row["cho2022"] == 0.0, row
            continue
        assert row["cho2022"] == pytest.approx(row["paper"], rel=0.10), row


def test_cho2022_accurate_numerics_damping_matters(tables):
    """With an accurate integrator and c = 100 N s/mm the vibration settles ~10x faster than the paper says."""
    (row,) = [r for r in tables["table5"].rows if r["damping_Nspmm"] == 100.0]
    assert row["cho2022_accurate"] < 0.2 * row["paper"]
    (row,) = [r for r in tables["table5"].rows if r["damping_Nspmm"] == 0.01]
    assert math.isnan(row["cho2022_accurate"])  # essentially undamped: not settled in 0.4 s


def test_cho2022_table9_parallelism_lever_arm():
    """Table 9 follows only when k4 PA acts with lever arm w; the literal arm gives ~1/4 (DESIGN.md)."""
    tab = R.table9()
    for row in tab.rows:
        if row["cs"] < 1.0 and row["pa_um"] > 0:
            assert row["cho2022_arm_w"] == pytest.approx(row["paper"], rel=0.05), row
            ratio = (row["cho2022"] - tab.rows[0]["cho2022"] * 0) / row["cho2022_arm_w"]
            assert ratio < 0.5


def test_reproduction_json_layout(tables):
    from stagelab.reproduce.common import Reproduction

    rep = Reproduction("Cho2022", tables=list(tables.values()))
    out = rep.to_json()
    assert set(out["table3"][1]) >= {"fo", "paper", "cho2022", "newton_euler", "rel_error", "status"}
    assert "mu" in out["table4"][0] and "damping_Nspmm" in out["table5"][0]
    assert {"cm", "cs"} <= set(out["table7"][0])
    assert len(out["table7"]) == 36 and len(out["table8"]) == 36
