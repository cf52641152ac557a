"""The reproduction's transcription of the papers agrees with the tests' own transcription.

``stagelab.reproduce.*.paper`` is what the reproduction compares with;
``tests/data/*.toml`` was typed separately from the papers for the tests.
Two transcriptions that agree cell by cell make a typing error in either unlikely.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from stagelab.dualstage.sim.calibrate import PAPER_TARGETS
from stagelab.lmstage.repeatability import PAPER as FIG28
from stagelab.reproduce.cho2022 import paper as cho
from stagelab.reproduce.pechgraber2025 import paper as pech

DATA = Path(__file__).resolve().parent / "data"


def _load(name: str) -> dict:
    return tomllib.loads((DATA / name).read_text(encoding="utf-8"))


#: The independent transcriptions, read once.
CHO_REF = _load("cho2022_tables.toml")
PECH_REF = _load("pechgraber2025_values.toml")


def _grid(values) -> list[list[float]]:
    return [[float(v) for v in row] for row in values]


def test_reference_files_name_their_source():
    for name, source in (("cho2022_tables.toml", "Appl. Sci. 2022, 12, 657"),
                         ("pechgraber2025_values.toml", "Precision Engineering 96 (2025)")):
        head = (DATA / name).read_text(encoding="utf-8").splitlines()[:12]
        assert any(source in line for line in head), name


def test_cho2022_tables_3_to_5_agree():
    p = cho.PAPER
    assert list(p["table3"]["fo"]) == CHO_REF["table3"]["fo"]
    assert list(p["table3"]["fem"]) == CHO_REF["table3"]["fem_urad"]
    assert list(p["table3"]["eq10"]) == CHO_REF["table3"]["eq10_urad"]
    assert list(p["table4"]["mu"]) == CHO_REF["table4"]["mu"]
    assert list(p["table4"]["yaw"]) == CHO_REF["table4"]["yaw_urad"]
    assert list(p["table5"]["damping_Nspmm"]) == CHO_REF["table5"]["damping_Nspmm"]
    assert list(p["table5"]["settling"]) == CHO_REF["table5"]["settling_ms"]


@pytest.mark.parametrize(("table", "name"), [("table7", "yaw_urad"), ("table8", "settling_ms"), ("table9", "yaw_urad"),
                                             ("table10", "settling_ms")])
def test_cho2022_grids_agree_cell_by_cell(table, name):
    assert _grid(cho.PAPER[table]) == _grid(CHO_REF[table][name])


def test_cho2022_grid_axes_and_table11_agree():
    assert list(cho.STUDY) == CHO_REF["table7"]["cm"] == CHO_REF["table7"]["cs"]
    assert [pa * 1e6 for pa in cho.PA_VALUES] == pytest.approx(CHO_REF["table9"]["pa_um"], abs=1e-9)
    assert cho.PAPER["table11"] == CHO_REF["table11"]
    assert cho.PAPER["fig12"]["settling_ms"] == CHO_REF["fig12"]["settling_ms"]
    assert list(FIG28["sigma_level_x"]) == CHO_REF["fig28"]["sigma_level_x"]
    assert list(FIG28["sigma_level_y"]) == CHO_REF["fig28"]["sigma_level_y"]


def test_cho2022_misprint_is_a_printed_cell():
    for (table, cm, cs), (compared_with, reason) in cho.MISPRINTS.items():
        printed = CHO_REF[table]["yaw_urad"][cho.STUDY.index(cm)][cho.STUDY.index(cs)]
        assert compared_with == -printed and "misprint" in reason


def test_pechgraber2025_values_agree():
    assert pech.CONTROL == PECH_REF["control"]
    assert pech.TABLE1_CONTROLLER == PECH_REF["table1_controller"]
    assert pech.SIM == PECH_REF["sim"]


def test_pechgraber2025_calibration_targets_agree():
    """The calibration of the disturbances (SI units) aims at the printed figures."""
    sim = PECH_REF["sim"]
    assert PAPER_TARGETS["static_rms"] == pytest.approx(sim["static_rms_nm"] * 1e-9, rel=1e-12)
    assert PAPER_TARGETS["moving_rms_10mm_s"] == pytest.approx(sim["moving_rms_10mm_s_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["moving_rms_100mm_s"] == pytest.approx(sim["moving_rms_100mm_s_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["spindle_hp_rms"] == pytest.approx(sim["spindle_hp_rms_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["spindle_trend"] == pytest.approx(sim["spindle_overall_um"] * 1e-6, rel=1e-12)
