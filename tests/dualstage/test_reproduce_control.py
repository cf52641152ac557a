"""The control section of `stagelab reproduce pechgraber2025`."""

import tomllib
from pathlib import Path

import pytest

from stagelab.reproduce.pechgraber2025 import control
from stagelab.results import Reproduction, Status

REF = tomllib.loads((Path(__file__).resolve().parents[1] / "data" / "pechgraber2025_values.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def rep(tmp_path_factory):
    figs = tmp_path_factory.mktemp("figs")
    return Reproduction("pechgraber2025", control.tables(progress=False, figures_dir=figs), control.figures(figs))


def test_section_tables_and_figures(rep):
    loops = rep.table("control_loops")
    assert loops.status is Status.REPRODUCED
    assert len(loops.rows) == 6
    fc = REF["control"]["crossover_hz"]
    assert all(abs(r["fc_hz"] / fc - 1) < 0.15 and r["stable"] for r in loops.rows)
    tuned = rep.table("control_tuned")
    for t, b in zip(tuned.rows, loops.rows):
        assert t["modulus_margin"] > b["modulus_margin"]
    statements = {r["statement"]: r for r in rep.table("control_statements").rows}
    assert any("240 Hz" in k and v["status"] == "not reproducible" for k, v in statements.items())
    assert len(rep.figures) == 2 and all(p.stat().st_size > 10_000 for p in rep.figures)
    assert "control_loops" in rep.to_json()
