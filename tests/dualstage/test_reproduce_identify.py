"""The identification section of `stagelab reproduce pechgraber2025` (round trip on simulated data)."""

from __future__ import annotations

import pytest

from stagelab.reproduce import pechgraber2025
from stagelab.reproduce.pechgraber2025 import identify as sec
from stagelab.results import Status


def test_round_trip_fast():
    """The section's round trip at 500 Hz (the section itself runs at 1 kHz, see the slow test)."""
    rt = sec.round_trip(dt=2e-3)
    truth, tr, fr = rt["truth"], rt["time"], rt["freq"]
    assert tr.unidentifiable == ("y_g",) and fr.unidentifiable == ("y_g",)
    for name in ("m_p", "x_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3"):
        for res in (tr, fr):
            e = res[name]
            assert abs(e.value - truth[name]) < 4 * e.std and abs(e.value / truth[name] - 1) < 1e-3, (res.domain, name)


@pytest.mark.slow
def test_round_trip_section(tmp_path):
    t, fit, nl = sec.tables(progress=False)
    # the paper's data are not published: Table 1 is not re-identified; the round trip beneath checks the workflow
    assert t.status is Status.NOT_REPRODUCIBLE and sec.UNPUBLISHED in t.note
    assert t.note.endswith("round-trip checks on simulated data: 11 of 11 pass")
    assert fit.status is None and fit.note.endswith("2 of 2 pass")
    rows = {r["parameter"]: r for r in t.rows}
    assert rows["y_g"]["status"].startswith("unidentifiable")
    for name in ("m_p", "x_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3", "J_xx + m_p y_g^2", "J_zz + m_p y_g^2"):
        assert abs(rows[name]["time_rel_error"]) < 1e-3, name
        assert abs(rows[name]["freq_rel_error"]) < 1e-3, name
    for name in ("m_p", "k1", "k2", "k3", "d1", "d2", "d3"):
        assert abs(rows[name]["time_error_over_std"]) < 4 and abs(rows[name]["freq_error_over_std"]) < 4, name
    assert all(r["converged"] for r in fit.rows)
    assert nl.status is Status.PREDICTED and "assumed" in nl.note
    nl_rows = {r["parameter"]: r for r in nl.rows}
    assert nl_rows["nrmse theta"]["estimate"] < 0.05
    paths = sec.figures(tmp_path)
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_round_trip_rows_are_checks_beneath_a_not_reproducible_figure():
    """Table 1 cannot be re-identified (label); each recovered parameter is a check that fails off the truth."""
    rt = sec.round_trip(dt=2e-3)
    t = sec._round_trip_table(rt)
    assert t.status is Status.NOT_REPRODUCIBLE
    assert f"0 of 12 cells within tolerance; 12 not reachable ({sec.UNPUBLISHED})" in t.note
    checked = {r["parameter"] for r in t.rows if r["status"] != "unidentifiable (held)" and "absorbs" not in r["status"]}
    assert len(checked) == 11 and all(r["status"] == "recovered" for r in t.rows if r["parameter"] in checked)
    assert t.note.endswith("round-trip checks on simulated data: 11 of 11 pass")
    off = sec._round_trip_table({**rt, "truth": {k: 1.01 * v for k, v in rt["truth"].items()}})
    assert off.status is Status.NOT_REPRODUCIBLE
    missed = "not recovered within 0.001 of the truth"
    assert all(r["status"] == missed for r in off.rows if r["parameter"] in checked)
    assert off.note.endswith(f"0 of 11 pass, 11 fail ({missed})")
    fit = sec._fit_table(rt["time"], rt["freq"])
    assert fit.status is None and fit.note.endswith("round-trip checks on simulated data: 2 of 2 pass")


def test_section_is_listed():
    assert sec in pechgraber2025.SECTIONS
