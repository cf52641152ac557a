"""Every table stagelab prints or reports states the unit of each numeric column.

The unit is in the header (``"length [mm]"``, a key suffix such as
``yaw_urad``, ``units=``) or row by row in a ``unit`` column. The command
walk records every :class:`stagelab.results.Table` a command builds (what it
prints and what its ``--html`` report shows) and checks each one.
"""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.report.model import as_result_tables, quantity_table
from stagelab.results import Table, column_unit, is_numeric

runner = CliRunner()


def test_column_unit_from_brackets_suffixes_and_dimensionless_keys():
    assert column_unit("length [mm]") == "mm"
    assert column_unit("yaw_urad") == "µrad" and column_unit("damping_Nspmm") == "N s/mm"
    assert column_unit("rel_error") == "-" and column_unit("status") == ""
    assert column_unit("_m") == ""  # a suffix alone is no key


def test_numeric_cells_are_numbers_and_number_only_text():
    assert all(is_numeric(v) for v in (1, 2.5, "80 / 0 / 0", "+-1.2", "60..71", [1.0, 2.0]))
    assert not any(is_numeric(v) for v in (True, None, "HSR20", "1.2 um", "newton-euler / accurate", float("nan")))


def test_a_numeric_column_without_unit_is_named():
    t = Table.from_lists("t", ["name", "length", "mass [kg]", "yaw_urad"], [["a", 1.0, 2.0, 3.0]])
    assert t.unitless_columns() == ["length"]
    assert t.header("yaw_urad") == "yaw_urad [µrad]" and t.header("mass [kg]") == "mass [kg]"
    q = Table.from_lists("q", ["quantity", "value", "unit"], [["yaw", 6.1, "urad"], ["mode", "open-loop", ""]])
    assert q.unitless_columns() == []
    assert Table.from_lists("q", ["quantity", "value", "unit"], [["n", 3, ""]]).unitless_columns() == ["value"]
    grid = Table.from_lists("yaw [urad]", ["cm", "0.0", "1.0"], [[0.0, 1.0, 2.0]], units={"cm": "-", "*": "urad"})
    assert grid.unitless_columns() == [] and grid.header("0.0") == "0.0"


def test_units_survive_rich_markup():
    from rich.console import Console

    console = Console(record=True, width=120)
    console.print(Table.from_lists("t [deg]", ["length [mm]", "l/w [-]"], [[1000.0, 0.4]]).rich())
    text = console.export_text()
    assert "length [mm]" in text and "l/w [-]" in text and "t [deg]" in text


def test_a_mapping_becomes_labelled_quantities_with_units():
    (t,) = as_result_tables(("Yaw", {"yaw_urad": 6.1, "inputs": {"damping_Nspmm": [10.0], "fo": 0.8},
                                     "study_tables_not_used": [], "servo_Hz": None}))
    assert [r["quantity"] for r in t.rows] == ["yaw", "inputs: damping", "inputs: fo"]
    assert [r["unit"] for r in t.rows] == ["µrad", "N s/mm", "-"]
    assert t.unitless_columns() == [] and quantity_table({}).rows == []


@pytest.fixture
def tables(monkeypatch):
    """Every Table built while the test runs."""
    made: list[Table] = []
    init = Table.__post_init__

    def record(self):
        init(self)
        made.append(self)

    monkeypatch.setattr(Table, "__post_init__", record)
    return made


def _walk(tables, args, tmp_path):
    result = runner.invoke(app, [*args, "--html", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    assert tables, "the command built no table"
    missing = {f"{t.title!r}: {t.unitless_columns()}" for t in tables if t.unitless_columns()}
    assert not missing, f"numeric columns without a unit in {' '.join(args[:2])}: {sorted(missing)}"
    return (tmp_path / "report" / "index.html").read_text(encoding="utf-8")


LMSTAGE_COMMANDS = {
    "yaw": ["yaw", "cho2022-no4", "--fo", "0.8", "--point", "cm"],
    "sweep-grid": ["sweep", "cho2022-no4", "--grid", "cm=0,0.8", "--grid", "pa=0:10um:10um", "--out", "{tmp}/s.nc",
                   "--no-progress"],
    "sweep-line": ["sweep", "cho2022-no4", "--grid", "cs=0,1", "--out", "{tmp}/s.nc", "--no-progress"],
    "design": ["design", "cho2022-xstage", "--budget", "20 kg", "--guides", "rail1=HSR35L", "--guides",
               "rail2=simply_supported", "--out", "{tmp}/d.toml"],
    "repeatability": ["repeatability", "cho2022-xstage", "--cycles", "2", "--points", "3"],
    "repeatability-no-weight": ["repeatability", "cho2022-no4", "--cycles", "2", "--points", "3"],
    "stage-list": ["stage", "list"],
}

DUALSTAGE_COMMANDS = {
    "modes": ["dualstage", "modes"],
    "loop": ["dualstage", "loop"],
    "tune": ["dualstage", "tune"],
    "export": ["dualstage", "export", "--out", "{tmp}/c.json"],
    "simulate": ["dualstage", "simulate", "--static", "0.05s", "--no-progress"],
    "experiment": ["dualstage", "experiment", "--out", "{tmp}/steps.csv"],
    "simulate-frf": ["dualstage", "simulate-frf", "--out", "{tmp}/f.csv", "--periods", "1"],
}


@pytest.mark.parametrize("name", sorted({**LMSTAGE_COMMANDS, **DUALSTAGE_COMMANDS}))
def test_every_numeric_column_of_a_command_has_a_unit(name, tables, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in {**LMSTAGE_COMMANDS, **DUALSTAGE_COMMANDS}[name]]
    if args[:2] == ["stage", "list"]:
        result = runner.invoke(app, args)
        assert result.exit_code == 0 and all(not t.unitless_columns() for t in tables)
        return
    _walk(tables, args, tmp_path)


def test_identification_tables_have_units(tables, tmp_path):
    steps, data = tmp_path / "steps.csv", tmp_path / "d.csv"
    assert runner.invoke(app, ["dualstage", "experiment", "--out", str(steps)]).exit_code == 0
    assert runner.invoke(app, ["dualstage", "simulate-data", "--inputs", str(steps), "--out", str(data)]).exit_code == 0
    _walk(tables, ["dualstage", "identify", str(data), "--free", "m_p,k1", "--stage-out", str(tmp_path / "i.toml")],
          tmp_path)
