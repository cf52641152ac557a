"""The control section of `stagelab reproduce pechgraber2025`."""

import pytest

from stagelab.reproduce.common import Reproduction, Status
from stagelab.reproduce.pechgraber2025_control import extend


@pytest.fixture(scope="module")
def rep(tmp_path_factory):
    return extend(Reproduction("pechgraber2025"), figures_dir=tmp_path_factory.mktemp("figs"), progress=False)


def test_section_tables_and_figures(rep):
    loops = rep.table("control_loops")
    assert loops.status is Status.REPRODUCED
    assert len(loops.rows) == 6
    assert all(abs(r["fc_rel_err"]) < 0.15 and r["stable"] for r in loops.rows)
    tuned = rep.table("control_tuned")
    for t, b in zip(tuned.rows, loops.rows):
        assert t["modulus_margin"] > b["modulus_margin"]
    statements = {r["statement"]: r for r in rep.table("control_statements").rows}
    assert any("240 Hz" in k and v["status"] == "not reproducible" for k, v in statements.items())
    assert len(rep.figures) == 2 and all(p.stat().st_size > 10_000 for p in rep.figures)
    assert "control_loops" in rep.to_json()
