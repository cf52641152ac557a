"""Reference tests against the tables of [Cho2022] (values as printed in the paper).

Tolerances follow the printed digits: Table 3 within 3 %, Table 4 within 1 %, Table 7
within 5 % or 0.1 urad, Tables 5 and 8 (numerics="cho2022") within 10 %.
Cells that cannot be reached are documented in docs/errata.md and tested
against stagelab's own value with the reason. The reference values come from
the tests' own transcription, tests/data/cho2022_tables.toml.
"""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from stagelab.lmstage import simulate
from stagelab.reproduce import cho2022 as R
from stagelab.reproduce.cho2022.grids import settling_grid
from stagelab.results import Reproduction, Status

REF = tomllib.loads((Path(__file__).resolve().parents[1] / "data" / "cho2022_tables.toml").read_text(encoding="utf-8"))
GRID = REF["table7"]["cs"]  # CM, CS values of Tables 7 and 8


def _ref(table: str, name: str, cm: float, cs: float) -> float:
    return REF[table][name][GRID.index(cm)][GRID.index(cs)]


@pytest.fixture(scope="module")
def tables():
    return {"table3": R.table3(), "table4": R.table4(), "table5": R.table5(), "table7": R.table7(), "table8": R.table8()}


def test_cho2022_table3_fo_sweep(tables):
    ref = dict(zip(REF["table3"]["fo"], REF["table3"]["eq10_urad"]))
    for row in tables["table3"].rows:
        if row["fo"] == 0.0:
            assert abs(row["cho2022"]) < 0.05  # paper 0.0; the -mu m g drift of y_p gives 0.015 urad
            assert abs(row["newton_euler"]) < 1e-9
            continue
        assert row["cho2022"] == pytest.approx(ref[row["fo"]], rel=0.03), row
    assert tables["table3"].status is Status.REPRODUCED


def test_cho2022_table4_friction_sweep(tables):
    ref = dict(zip(REF["table4"]["mu"], REF["table4"]["yaw_urad"]))
    for row in tables["table4"].rows:
        assert row["cho2022"] == pytest.approx(ref[row["mu"]], rel=0.01), row


# CM 20 % / CS 100 %: the yaw at t = 0.1 s still carries the undecayed vibration
# (settling about 137 ms > 100 ms), so the cell is the phase of an oscillation:
# stagelab -3.17 urad against the printed -3.01 (5.3 %, 0.16 urad). docs/errata.md, erratum 5.
UNREACHED_T7 = {(0.2, 1.0)}


def test_cho2022_table7_cm_cs_grid(tables):
    for row in tables["table7"].rows:
        key = (row["cm"], row["cs"])
        if key in UNREACHED_T7:
            assert row["status"] == "not reproducible" and row["note"], row
            continue
        target = _ref("table7", "yaw_urad", *key)
        if key == (1.0, 0.0):
            target = -target  # sign misprint (see test_cho2022_table7_cell_cm100_cs0_misprint)
        assert abs(row["cho2022"] - target) <= max(0.05 * abs(target), 0.1), row
        assert row["status"].startswith("reproduced"), row
    # one reachable cell outside its tolerance: the table is not reproduced
    assert tables["table7"].status is Status.NOT_REPRODUCIBLE


def test_cho2022_table7_cell_cm20_cs100_is_the_phase_of_a_ringing_oscillation(tables, no4):
    """The one cell outside 5 % / 0.1 urad: the vibration has not settled at the read-out (t = 0.1 s),
    and the printed value lies inside the band the yaw still swings through at that time."""
    (row,) = [r for r in tables["table7"].rows if (r["cm"], r["cs"]) == (0.2, 1.0)]
    res = simulate(no4.with_study(cm=0.2, cs=1.0), "cho2022", t_end=0.1)
    assert res.yaw * 1e6 == pytest.approx(row["cho2022"], abs=1e-3)
    assert math.isnan(res.settling_time)  # not settled within the acceleration phase
    held = settling_grid([no4.with_study(cm=0.2, cs=1.0)], "cho2022", "accurate")[0]
    assert held > 0.1
    last = res.theta[res.t >= 0.094] * 1e6  # about one yaw period (5.6 ms) before the read-out
    amplitude = 0.5 * (last.max() - last.min())
    assert amplitude > 0.1  # the ringing exceeds the tolerance, so the cell is phase-sensitive
    assert abs(row["cho2022"] - _ref("table7", "yaw_urad", 0.2, 1.0)) < amplitude


def test_cho2022_table7_cell_cm100_cs0_misprint(tables):
    """Printed -6.02; the model gives +6.0 like the whole CS 0 column and the rest of the CM 100 % row."""
    rows = {(r["cm"], r["cs"]): r for r in tables["table7"].rows}
    row = rows[(1.0, 0.0)]
    printed = _ref("table7", "yaw_urad", 1.0, 0.0)
    assert printed == -6.02 and row["paper"] == printed and row["compared_with"] == -printed
    assert row["cho2022"] == pytest.approx(-printed, rel=0.05)
    column = [rows[(cm, 0.0)]["cho2022"] for cm in GRID[:-1]]
    assert min(column) > 0 and row["cho2022"] == pytest.approx(np.mean(column), rel=0.05)
    assert rows[(1.0, 0.2)]["cho2022"] > 0 and _ref("table7", "yaw_urad", 1.0, 0.2) > 0  # the printed neighbour is positive
    assert row["status"] == "reproduced (misprint)"


def test_cho2022_table7_barely_depends_on_cm(tables):
    """Eq. (10) about the pole: CM only enters through the inertia."""
    rows = [r for r in tables["table7"].rows if r["cs"] == 0.4]
    values = [r["cho2022"] for r in rows]
    assert max(values) - min(values) < 0.02
    ne = {r["cm"]: r["newton_euler"] for r in rows}
    assert abs(ne[0.8]) < 1e-6 * abs(ne[0.0])  # newton-euler: zero yaw at CM = FO


def test_cho2022_table5_damping_settling(tables):
    ref = dict(zip(REF["table5"]["damping_Nspmm"], REF["table5"]["settling_ms"]))
    for row in tables["table5"].rows:
        assert row["cho2022"] == pytest.approx(ref[row["damping_Nspmm"]], rel=0.10), row
    # the paper's integrator (numerics="cho2022") is chosen to match: calibrated, said in the note
    assert tables["table5"].status is Status.CALIBRATED and "numerics='cho2022'" in tables["table5"].note


def test_cho2022_table8_settling_grid(tables):
    for row in tables["table8"].rows:
        if row["cs"] == 0.8:
            # no transient in the literal model: the yaw never leaves the band (errata)
            assert row["cho2022"] == 0.0, row
            assert row["status"] == "not reproducible" and row["note"], row
            continue
        assert row["cho2022"] == pytest.approx(_ref("table8", "settling_ms", row["cm"], row["cs"]), rel=0.10), row
        assert row["status"] == "calibrated", row
    assert tables["table8"].status is Status.CALIBRATED
    assert "6 not reachable" in tables["table8"].note and "numerics='cho2022'" in tables["table8"].note


def test_cho2022_accurate_numerics_damping_matters(tables):
    """With an accurate integrator and c = 100 N s/mm the vibration settles ~10x faster than the paper says."""
    (row,) = [r for r in tables["table5"].rows if r["damping_Nspmm"] == 100.0]
    assert row["cho2022_accurate"] < 0.2 * REF["table5"]["settling_ms"][REF["table5"]["damping_Nspmm"].index(100.0)]
    (row,) = [r for r in tables["table5"].rows if r["damping_Nspmm"] == 0.01]
    assert math.isnan(row["cho2022_accurate"])  # essentially undamped: not settled in 0.4 s


def test_cho2022_table9_parallelism_lever_arm():
    """Table 9 follows only when k4 PA acts with lever arm w; the literal arm gives ~1/4."""
    tab = R.table9()
    at_zero = {r["cs"]: r for r in tab.rows if r["pa_um"] == 0.0}
    pa = REF["table9"]["pa_um"]
    for row in tab.rows:
        if row["cs"] < 1.0 and row["pa_um"] > 0:
            paper = REF["table9"]["yaw_urad"][GRID.index(row["cs"])][pa.index(row["pa_um"])]
            assert row["cho2022"] == pytest.approx(paper, rel=0.05), row  # cho2022 column: the arm-w reading
            zero = at_zero[row["cs"]]
            # PA sensitivity of the literal lever arm against the arm-w reading: about a quarter
            ratio = (row["cho2022_physical_pa"] - zero["cho2022_physical_pa"]) / (row["cho2022"] - zero["cho2022"])
            assert 0.15 < ratio < 0.35, row


def test_reproduction_json_layout(tables):
    rep = Reproduction("Cho2022", tables=list(tables.values()))
    out = rep.to_json()
    assert set(out["table3"][1]) >= {"fo", "paper", "cho2022", "newton_euler", "rel_error", "status"}
    assert "mu" in out["table4"][0] and "damping_Nspmm" in out["table5"][0]
    assert {"cm", "cs"} <= set(out["table7"][0])
    assert len(out["table7"]) == 36 and len(out["table8"]) == 36


def test_cho2022_literal_reading_each_piece_needed():
    """Eq. (10) read literally: x_p in the lever arms, y_p(0) = centre of stiffness, the lateral -mu m g and the open-loop
    drive are each needed for Tables 3, 4, 7 (docs/errata.md, errata 1 and 4)."""
    rows = {(r["case"], r["cell"]): r for r in R.literal_reading().rows}
    literal = "literal reading (stagelab's cho2022)"
    for cell in ("FO 80 %", "mu 0.002", "mu 0.2"):
        assert rows[(literal, cell)]["status"] == "within the tolerance"
    assert abs(rows[("without the travel x_p in the lever arms", "mu 0.002")]["rel_error"]) > 0.01
    assert abs(rows[("without the lateral -mu m g of the y-equation", "mu 0.2")]["rel_error"]) > 0.01
    assert rows[("y_p(0) = 0 instead of the centre of stiffness", "CM 0 / CS 80 %")]["value"] > 5.0
    for form in ("cho2022", "newton-euler"):
        servo = rows[(f"position servo 30 Hz ({form})", "FO 80 %")]
        assert servo["value"] > 1.03 * 6.0, servo  # pushing against friction too: more yaw than Table 3
