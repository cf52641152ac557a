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
    # the layout of issue 5, exactly: nothing more, nothing less
    assert set(j) == {"stiction", "sliding", "mimo_stable"}
    for reg in ("stiction", "sliding"):
        assert set(j[reg]) == {"yaw", "pitch", "translation"}
        for ch in ("yaw", "pitch", "translation"):
            d = j[reg][ch]
            assert set(d) == {"crossover_hz", "phase_margin_deg", "gain_margin_db", "modulus_margin"}
            assert all(isinstance(v, float) for v in d.values())
            assert 60 < d["crossover_hz"] < 100
    assert j["mimo_stable"] is True
    assert "Loop analysis" in r.output
    # the printed table carries the same numbers (4 significant digits)
    assert f"{j['stiction']['yaw']['crossover_hz']:.4g}" in r.output


def test_loop_discrete_with_plot(app, tmp_path):
    png = tmp_path / "loop.png"
    out = tmp_path / "loop_d.json"
    r = CliRunner().invoke(app, ["dualstage", "loop", "--discrete", "--delay", "--plot", str(png), "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 10_000
    j = json.loads(out.read_text())
    assert set(j) == {"stiction", "sliding", "mimo_stable"} and j["mimo_stable"] is True
    # one-sample delay at 10 kHz: about 360 * 80 / 10000 = 2.9 deg less phase margin than continuous
    assert 20 < j["stiction"]["yaw"]["phase_margin_deg"] < 26


def test_tune_reports_gains_and_loop_table(app, tmp_path):
    out = tmp_path / "tune.json"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    g = j["gains"]["all"]
    assert g["design_crossover_hz"] == pytest.approx(80, rel=0.02)
    assert g["design_phase_margin_deg"] == pytest.approx(40, abs=1)
    assert min(g["kp"], g["ki"], g["kd"], g["tf"]) > 0
    assert set(j["loops"]) == {"stiction", "sliding", "mimo_stable"}
    assert j["loops"]["mimo_stable"] is True
    assert len(j["notches"]) == 14 and j["target"]["notch_source"] == "Table 1"
    assert "Tuned PID" in r.output and "Loop table with the tuned controller" in r.output


def test_tune_auto_notch_from_frd_csv(app, tmp_path):
    from stagelab.control import write_frd_csv

    f = np.geomspace(1, 4000, 3000)
    s = 2j * np.pi * f
    H = 1 / s**2
    modes = [(260.0, 0.01, 0.05), (720.0, 0.005, 0.03), (1900.0, 0.02, 0.1)]
    for fm, z, g in modes:
        wm = 2 * np.pi * fm
        H = H + g / (s**2 + 2 * z * wm * s + wm**2)
    csv = write_frd_csv(tmp_path / "channel.csv", f, H)
    out = tmp_path / "tune.json"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--auto-notch", str(csv),
                                 "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    assert [n["f0_hz"] for n in j["notches"]] == pytest.approx([m[0] for m in modes], rel=0.02)
    assert j["target"]["notch_source"].startswith("placed from")
    # the tuned controller on the measured response itself (modes included) keeps the targets
    assert j["frd_loop"]["crossover_hz"] == pytest.approx(80, rel=0.02)
    assert j["frd_loop"]["phase_margin_deg"] == pytest.approx(40, abs=1)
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


@pytest.mark.parametrize("args,needle", [
    (["export", "--format", "xml", "--out", "{tmp}/x"], "expected --format json or c"),
    (["tune", "--pm", "120"], "phase margin"),
    (["tune", "--fc", "-5"], "positive crossover"),
    (["tune", "--fc", "80", "--pm", "89"], "phase lead"),
    (["export", "--fs", "4000", "--out", "{tmp}/y.json"], "Nyquist"),
    (["loop", "--discrete", "--fs", "0"], "sampling frequency"),
    (["export", "--format", "c", "--out", "{tmp}/a_file/x.h"], "cannot write"),
    (["export", "--out", "{tmp}"], "cannot write"),
    (["tune", "--auto-notch", "{tmp}/none.csv"], "cannot read FRD file"),
    (["tune", "--auto-notch", "{tmp}/none.csv", "--no-notches"], "exclude each other"),
    (["loop", "no-such-stage"], "unknown stage"),
])
def test_bad_inputs_exit_2_with_one_clear_line(app, tmp_path, args, needle):
    (tmp_path / "a_file").write_text("not a directory")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = CliRunner().invoke(app, ["dualstage", *args])
    assert r.exit_code == 2, r.output
    assert needle in r.output
    assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit)
    err = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error:"), r.output


def test_loop_html_report(app, tmp_path):
    r = CliRunner().invoke(app, ["dualstage", "loop", "--html", str(tmp_path)])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "index.html").read_text()
    assert "crossover_hz" in text and "data:image/png;base64," in text
