"""The one rule that turns cell flags into a status (stagelab.results.derive_status)."""

from __future__ import annotations

import pytest

from stagelab.errors import StageConfigError
from stagelab.results import Cell, Reproduction, Status, Table, derive_status, status_note

OK = Cell(True)
MISS = Cell(False, reason="outside 5 %")
CAL = Cell(True, calibrated_by="numerics chosen to match")
PRED = Cell(predicted=True)
GONE = Cell(None, reachable=False, reason="input not in the paper")
WF = Cell(True, workflow=True)


@pytest.mark.parametrize(
    ("cells", "status"),
    [
        ([OK, OK], Status.REPRODUCED),
        ([OK, PRED], Status.REPRODUCED),
        ([OK, GONE], Status.REPRODUCED),
        ([OK, MISS], Status.NOT_REPRODUCIBLE),
        ([CAL, OK], Status.CALIBRATED),
        ([CAL, GONE], Status.CALIBRATED),
        ([CAL, MISS], Status.NOT_REPRODUCIBLE),
        ([PRED, PRED], Status.PREDICTED),
        ([GONE, PRED], Status.NOT_REPRODUCIBLE),
        ([GONE], Status.NOT_REPRODUCIBLE),
        ([WF, WF], None),
        ([WF, Cell(False, workflow=True, reason="not recovered")], None),
        ([GONE, WF], Status.NOT_REPRODUCIBLE),
        ([OK, Cell(False, workflow=True, reason="not recovered")], Status.REPRODUCED),
    ],
)
def test_status_follows_the_rule(cells, status):
    assert derive_status(cells) is status


def test_one_cell_outside_its_tolerance_spoils_any_number_of_good_ones():
    assert derive_status([OK] * 99 + [MISS]) is Status.NOT_REPRODUCIBLE


def test_cells_need_reasons_and_a_comparison():
    with pytest.raises(StageConfigError, match="reason"):
        Cell(False)
    with pytest.raises(StageConfigError, match="reason"):
        Cell(None, reachable=False)
    with pytest.raises(StageConfigError, match="predicted or unreachable"):
        Cell()
    with pytest.raises(StageConfigError, match="at least one cell"):
        derive_status([])


def test_table_status_is_derived_and_a_contradicting_label_is_refused():
    t = Table.from_cells("t", "T", ["a"], [{"a": 1}, {"a": 2}], [OK, GONE], "note")
    assert t.status is Status.REPRODUCED
    assert t.note.startswith("note; 1 of 2 cells within tolerance; 1 not reachable (input not in the paper)")
    with pytest.raises(StageConfigError, match="its cells give 'not reproducible'"):
        Table("t", "T", ["a"], [], Status.REPRODUCED, "", (MISS,))


def test_round_trip_checks_label_nothing_and_are_counted_apart():
    t = Table.from_cells("rt", "T", ["a"], [{"a": 1}], [GONE, WF, Cell(False, workflow=True, reason="not recovered")])
    assert t.status is Status.NOT_REPRODUCIBLE
    assert t.note == ("0 of 1 cells within tolerance; 1 not reachable (input not in the paper); "
                      "round-trip checks on simulated data: 1 of 2 pass, 1 fail (not recovered)")
    support = Table.from_cells("fit", "T", ["a"], [{"a": 1}], [WF, WF], "supporting")
    assert support.status is None and support.status_text == "" and support.note.endswith("2 of 2 pass")
    with pytest.raises(StageConfigError, match="no label"):
        Table("t", "T", ["a"], [], Status.PREDICTED, "", (WF,))


def test_status_note_names_the_calibration():
    assert "calibrated: numerics chosen to match" in status_note([CAL, OK])
    assert status_note([PRED]) == ""


def test_table_renders_as_text_rich_and_html():
    t = Table.from_cells("t3", "Table 3 <x>", ["fo", "paper"], [{"fo": 0.2, "paper": 1.5}], [OK])
    assert "Table 't3'" in repr(t) and "[reproduced]" in repr(t) and "1.5" in t.text()
    assert "&lt;x&gt;" in t.to_html() and "<td class=\"num\">1.5</td>" in t._repr_html_()
    assert t.rich("Cho2022").title == "[Cho2022] Table 3 <x>"
    rep = Reproduction("Cho2022", [t])
    assert rep.to_json()["status"]["t3"] == {"status": "reproduced", "note": t.note, "title": "Table 3 <x>"}
    assert "<h4>Reproduction of [Cho2022]" in rep._repr_html_()
