"""CLI: stagelab dualstage loop | tune | export (registered on a test group)."""

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from stagelab.cli.dualstage_control import register


@pytest.fixture(scope="module")
def app():
    root = typer.Typer()
    group = typer.Typer()
    register(group)
    root.add_typer(group, name="dualstage")
    return root


def test_loop_json_schema(app, tmp_path):
    out = tmp_path / "loop.json"
    r = CliRunner().invoke(app, ["dualstage", "loop", "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    for reg in ("stiction", "sliding"):
        for ch in ("yaw", "pitch", "translation"):
            d = j[reg][ch]
            assert set(d) >= {"crossover_hz", "phase_margin_deg", "gain_margin_db", "modulus_margin"}
            assert 60 < d["crossover_hz"] < 100
    assert j["mimo_stable"] is True
    assert "Loop analysis" in r.output


def test_loop_discrete_with_plot(app, tmp_path):
    png = tmp_path / "loop.png"
    r = CliRunner().invoke(app, ["dualstage", "loop", "--discrete", "--delay", "--plot", str(png)])
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 10_000


def test_tune_reports_gains_and_loop_table(app, tmp_path):
    out = tmp_path / "tune.json"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    g = j["gains"]["all"]
    assert g["design_crossover_hz"] == pytest.approx(80, rel=0.02)
    assert g["design_phase_margin_deg"] == pytest.approx(40, abs=1)
    assert j["loops"]["mimo_stable"] is True


def test_export_json_and_c(app, tmp_path):
    from stagelab.control import freqresp_discrete, read_json
    from stagelab.dualstage.controller import table1_controller

    out = tmp_path / "ctrl.json"
    r = CliRunner().invoke(app, ["dualstage", "export", "--format", "json", "--fs", "10000", "--out", str(out)])
    assert r.exit_code == 0, r.output
    doc = read_json(out)
    f = np.geomspace(1, 4000, 100)
    ref = table1_controller().discretize(10_000.0).frequency_response(f)
    assert np.max(np.abs(freqresp_discrete(doc["channels"]["yaw"]["sos"], f, 10_000.0) / ref - 1)) < 1e-9
    assert set(doc["matrices"]) == {"U_inv_stiction", "U_inv_sliding", "force_stiction", "force_sliding"}
    h = tmp_path / "ctrl.h"
    r = CliRunner().invoke(app, ["dualstage", "export", "--format", "c", "--out", str(h)])
    assert r.exit_code == 0, r.output
    text = h.read_text()
    assert "stagelab_ds_yaw_sos[15][6]" in text and "stagelab_ds_u_inv_sliding[3][3]" in text


def test_bad_inputs_exit_2_with_a_clear_line(app, tmp_path):
    r = CliRunner().invoke(app, ["dualstage", "export", "--format", "xml", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "expected --format json or c" in r.output
    r = CliRunner().invoke(app, ["dualstage", "tune", "--pm", "120"])
    assert r.exit_code == 2 and "phase margin" in r.output
    r = CliRunner().invoke(app, ["dualstage", "export", "--fs", "4000", "--out", str(tmp_path / "y.json")])
    assert r.exit_code == 2 and "Nyquist" in r.output


def test_loop_html_report(app, tmp_path):
    r = CliRunner().invoke(app, ["dualstage", "loop", "--html", str(tmp_path)])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "index.html").read_text()
    assert "crossover_hz" in text and "data:image/png;base64," in text
