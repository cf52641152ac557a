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


@pytest.fixture(scope="module")
def cho_ref() -> dict:
    return _load("cho2022_tables.toml")


@pytest.fixture(scope="module")
def pech_ref() -> dict:
    return _load("pechgraber2025_values.toml")


def _grid(values) -> list[list[float]]:
    return [[float(v) for v in row] for row in values]


def test_reference_files_name_their_source():
    for name, source in (("cho2022_tables.toml", "Appl. Sci. 2022, 12, 657"),
                         ("pechgraber2025_values.toml", "Precision Engineering 96 (2025)")):
        head = (DATA / name).read_text(encoding="utf-8").splitlines()[:12]
        assert any(source in line for line in head), name


def test_cho2022_tables_3_to_5_agree(cho_ref):
    p = cho.PAPER
    assert list(p["table3"]["fo"]) == cho_ref["table3"]["fo"]
    assert list(p["table3"]["fem"]) == cho_ref["table3"]["fem_urad"]
    assert list(p["table3"]["eq10"]) == cho_ref["table3"]["eq10_urad"]
    assert list(p["table4"]["mu"]) == cho_ref["table4"]["mu"]
    assert list(p["table4"]["yaw"]) == cho_ref["table4"]["yaw_urad"]
    assert list(p["table5"]["damping_Nspmm"]) == cho_ref["table5"]["damping_Nspmm"]
    assert list(p["table5"]["settling"]) == cho_ref["table5"]["settling_ms"]


@pytest.mark.parametrize(("table", "name"), [("table7", "yaw_urad"), ("table8", "settling_ms"), ("table9", "yaw_urad"),
                                             ("table10", "settling_ms")])
def test_cho2022_grids_agree_cell_by_cell(cho_ref, table, name):
    assert _grid(cho.PAPER[table]) == _grid(cho_ref[table][name])


def test_cho2022_grid_axes_and_table11_agree(cho_ref):
    assert list(cho.STUDY) == cho_ref["table7"]["cm"] == cho_ref["table7"]["cs"]
    assert [pa * 1e6 for pa in cho.PA_VALUES] == pytest.approx(cho_ref["table9"]["pa_um"], abs=1e-9)
    assert cho.PAPER["table11"] == cho_ref["table11"]
    assert cho.PAPER["fig12"]["settling_ms"] == cho_ref["fig12"]["settling_ms"]
    assert list(FIG28["sigma_level_x"]) == cho_ref["fig28"]["sigma_level_x"]
    assert list(FIG28["sigma_level_y"]) == cho_ref["fig28"]["sigma_level_y"]


def test_cho2022_misprint_is_a_printed_cell(cho_ref):
    for (table, cm, cs), (compared_with, reason) in cho.MISPRINTS.items():
        printed = cho_ref[table]["yaw_urad"][cho.STUDY.index(cm)][cho.STUDY.index(cs)]
        assert compared_with == -printed and "misprint" in reason


def test_pechgraber2025_values_agree(pech_ref):
    assert pech.CONTROL == pech_ref["control"]
    assert pech.TABLE1_CONTROLLER == pech_ref["table1_controller"]
    assert pech.SIM == pech_ref["sim"]


def test_pechgraber2025_calibration_targets_agree(pech_ref):
    """The calibration of the disturbances (SI units) aims at the printed figures."""
    sim = pech_ref["sim"]
    assert PAPER_TARGETS["static_rms"] == pytest.approx(sim["static_rms_nm"] * 1e-9, rel=1e-12)
    assert PAPER_TARGETS["moving_rms_10mm_s"] == pytest.approx(sim["moving_rms_10mm_s_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["moving_rms_100mm_s"] == pytest.approx(sim["moving_rms_100mm_s_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["spindle_hp_rms"] == pytest.approx(sim["spindle_hp_rms_um"] * 1e-6, rel=1e-12)
    assert PAPER_TARGETS["spindle_trend"] == pytest.approx(sim["spindle_overall_um"] * 1e-6, rel=1e-12)
