"""[Cho2022] Tables 9 and 10 (parallelism) reproduced by the design-study section.

Tolerances: Table 9 in the cho2022 formulation with the paper's PA reading
(k4 PA on moment arm w), 5 % or 0.1 urad per cell (the paper prints 3
significant digits), except the CS 100 % row (documented in docs/errata.md:
k4 = 0 makes PA ineffective and Eq. (10) gives the case negative). Table 10
(numerics="cho2022") with the physical lever arm: 5 % for the cells labelled
"reproduced" (the PA 0 column, the CS 0 % and 100 % rows), 15 % for all but the
CS = CM 80 % row (no transient at PA = 0 in the literal model; the row stays
16-38 % low); every cell outside 5 % is labelled "not reproducible" with a reason.
Both tables use a reading or numerical setting chosen to match the paper, so
their cells within tolerance are "calibrated". Reference values from
tests/data/cho2022_tables.toml.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from stagelab.reproduce import cho2022
from stagelab.reproduce.cho2022.figures import figures
from stagelab.results import Status

REF = tomllib.loads((Path(__file__).resolve().parents[1] / "data" / "cho2022_tables.toml").read_text(encoding="utf-8"))
CS = REF["table7"]["cs"]
PA = REF["table9"]["pa_um"]


def _ref(table: str, name: str, row: dict) -> float:
    return REF[table][name][CS.index(row["cs"])][PA.index(row["pa_um"])]


@pytest.fixture(scope="module")
def t9():
    return cho2022.table9()


@pytest.fixture(scope="module")
def t10():
    return cho2022.table10()


def test_table9_cho2022_paper_pa_reading(t9):
    for row in t9.rows:
        if row["cs"] == 1.0:
            continue
        paper = _ref("table9", "yaw_urad", row)
        tol = max(0.05 * abs(paper), 0.1)
        assert abs(row["cho2022"] - paper) <= tol, row
    assert t9.status is Status.CALIBRATED and "moment arm w" in t9.note


def test_table9_cs100_row_is_pa_independent_and_negative(t9):
    rows = [r for r in t9.rows if r["cs"] == 1.0]
    values = {round(r["cho2022"], 9) for r in rows}
    assert len(values) == 1 and rows[0]["cho2022"] < 0
    assert all(r["status"] == "not reproducible" for r in rows)


def test_table9_physical_pa_is_about_a_quarter_of_the_paper(t9):
    for cs in (0.0, 0.2, 0.4, 0.6, 0.8):
        rows = {r["pa_um"]: r for r in t9.rows if r["cs"] == cs}
        paper_slope = rows[20.0]["cho2022"] - rows[0.0]["cho2022"]
        phys_slope = rows[20.0]["newton_euler"] - rows[0.0]["newton_euler"]
        assert 0.2 < phys_slope / paper_slope < 0.3


def test_table10_settling_with_the_paper_integrator(t10):
    checked = 0
    for row in t10.rows:
        if row["cs"] == 0.8:
            continue
        checked += 1
        paper = _ref("table10", "settling_ms", row)
        assert abs(row["cho2022"] - paper) <= 0.15 * paper, row
    assert checked == 25


def test_table10_labels_follow_the_5_percent_tolerance_and_give_reasons(t10):
    for row in t10.rows:
        within = row["rel_error"] is not None and abs(row["rel_error"]) <= 0.05
        # within: calibrated (numerics='cho2022' is chosen to match the paper)
        assert row["status"] == ("calibrated" if within else "not reproducible"), row
        if not within:
            assert row["note"], row
    assert sum(r["status"] == "calibrated" for r in t10.rows) >= 14
    assert all(r["status"] == "calibrated" for r in t10.rows if r["cs"] in (0.0, 1.0))
    # reachable cells outside the tolerance: the table is not reproducible, whatever their number
    assert t10.status is Status.NOT_REPRODUCIBLE


def test_table9_labels_and_notes(t9):
    for row in t9.rows:
        paper = _ref("table9", "yaw_urad", row)
        if row["status"] != "reproduced" or abs(row["cho2022"] - paper) > 0.05 * abs(paper):
            assert row["note"], row


def test_table10_cs0_row_within_5_percent(t10):
    for row in t10.rows:
        if row["cs"] == 0.0:
            paper = _ref("table10", "settling_ms", row)
            assert abs(row["cho2022"] - paper) <= 0.05 * paper, row


@pytest.mark.slow  # ~15 s: every figure of the design studies
def test_study_figures_are_written_and_labelled(tmp_path):
    paths, tab = figures(tmp_path)
    names = {p.name for p in paths}
    for fig in ("fig11", "fig12", "fig16", "fig18", "fig19", "fig20", "fig21", "fig23_decel_cho2022", "fig23_decel_newton-euler"):
        assert any(fig in n for n in names), fig
    assert all(p.stat().st_size > 10_000 for p in paths)
    labels = {r["figure"]: r for r in tab.rows}
    assert all(r["status"] in ("reproduced", "calibrated", "not reproducible", "predicted") and r["note"] for r in labels.values())
    # a figure has the status of the table it plots
    assert labels["Fig. 21"]["status"] == "not reproducible" and labels["Fig. 19"]["status"] == "calibrated"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # atomic writes leave no temporary files
