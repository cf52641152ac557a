"""CLI: stagelab dualstage loop | tune | export (registered on a test group)."""

import json
import shutil
import subprocess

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
    # the documented layout, exactly: nothing more, nothing less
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
    assert "smallest singular value over the blend" in r.output
    assert "PM [deg]" in r.output and "GM [dB]" in r.output  # units not eaten as rich markup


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
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--on", "unit-mass",
                                 "--json", str(out)])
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
    from stagelab.linear.frd import FRD, write_frd_csv

    f = np.geomspace(1, 4000, 3000)
    s = 2j * np.pi * f
    H = 1 / s**2
    modes = [(260.0, 0.01, 0.05), (720.0, 0.005, 0.03), (1900.0, 0.02, 0.1)]
    for fm, z, g in modes:
        wm = 2 * np.pi * fm
        H = H + g / (s**2 + 2 * z * wm * s + wm**2)
    csv = write_frd_csv(FRD(f, H), tmp_path / "channel.csv")
    out = tmp_path / "tune.json"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--on", "unit-mass",
                                 "--auto-notch", str(csv), "--json", str(out)])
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
    from stagelab.dualstage.control.spec import read_controller

    out = tmp_path / "ctrl.json"
    r = CliRunner().invoke(app, ["dualstage", "export", "--format", "json", "--fs", "10000", "--out", str(out)])
    assert r.exit_code == 0, r.output
    doc = read_json(out)
    f = np.geomspace(1, 4000, 100)
    # independent reference: python-control's Tustin per section (notches pre-warped at their centre)
    import control as ct

    c = read_controller("pechgraber2025").channels[0]
    z = np.exp(2j * np.pi * f / 1e4)
    ref = np.ones(f.shape, complex)
    for i, row in enumerate(c.sos()):
        wp = None if i == 0 else 2 * np.pi * c.notches[i - 1].f0
        sec = ct.sample_system(ct.tf(np.trim_zeros(row[:3], "f"), np.trim_zeros(row[3:], "f")), 1e-4, "tustin",
                               prewarp_frequency=wp)
        ref = ref * np.asarray(sec(z)).ravel()
    for ch in ("yaw", "pitch", "translation"):
        assert doc["channels"][ch]["n_sections"] == 15  # PID + 14 notches, one biquad each, never multiplied out
        assert np.max(np.abs(freqresp_discrete(doc["channels"][ch]["sos"], f, 10_000.0) / ref - 1)) < 1e-9
    assert set(doc["matrices"]) == {"U_inv_stiction", "U_inv_sliding", "force_stiction", "force_sliding"}
    # the transforms are the decoupling of Eq. (27): U^-1 U = I and U^T W_r (W_r^-1 U^-T) = I, per regime
    from stagelab.dualstage.model.linear import linear_model
    from stagelab.dualstage.control.modal import modal_decoupling

    for reg in ("stiction", "sliding"):
        md = modal_decoupling(linear_model("pechgraber2025", reg))
        assert np.allclose(doc["matrices"][f"U_inv_{reg}"] @ md.U, np.eye(3), atol=1e-12)
        assert np.allclose(md.U.T @ md.W @ doc["matrices"][f"force_{reg}"], np.eye(3), atol=1e-12)
    assert doc["crossfade"]["T_s"] == 1.0 and doc["meta"]["crossfade"]["w_sliding"][-1] == 1.0
    assert doc["scalars"]["coarse_kp_rev_per_s_per_m"] == 1350.0
    h = tmp_path / "ctrl.h"
    r = CliRunner().invoke(app, ["dualstage", "export", "--format", "c", "--out", str(h)])
    assert r.exit_code == 0, r.output
    text = h.read_text()
    assert "stagelab_ds_yaw_sos[15][6]" in text and "stagelab_ds_u_inv_sliding[3][3]" in text
    assert "stagelab_ds_crossfade_weight" in text and "STAGELAB_DS_CROSSFADE_T_S 1.0" in text


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed: the C header cannot be compiled here")
def test_exported_c_header_compiles_and_runs_the_loop_like_python(app, tmp_path):
    from scipy import signal as sps

    from stagelab.control import read_json

    h = tmp_path / "ds.h"
    assert CliRunner().invoke(app, ["dualstage", "export", "--format", "c", "--delay", "--out", str(h)]).exit_code == 0
    js = tmp_path / "ds.json"
    assert CliRunner().invoke(app, ["dualstage", "export", "--delay", "--out", str(js)]).exit_code == 0
    doc = read_json(js)
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off", "-O0"]
    r = subprocess.run(["gcc", *flags, "-fsyntax-only", "-x", "c", str(h)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    # one controller step of Fig. 7 at half-way through the cross-fade: nu = U^-1(w) q, f_dec = C(e), f = T(w) f_dec
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "ds.h"\n'
        "int main(void) {\n"
        "    double st[3][STAGELAB_DS_YAW_NSEC][2] = {{{0}}};\n"
        "    double Tm[3][3], Tf[3][3], q[3] = {1e-6, -2e-6, 3e-6}, nu[3], fd[3], fr[3];\n"
        "    double w = stagelab_ds_crossfade_weight(0.5, 1);\n"
        "    stagelab_ds_blend(&stagelab_ds_u_inv_stiction[0][0], &stagelab_ds_u_inv_sliding[0][0], w, &Tm[0][0], 9);\n"
        "    stagelab_ds_blend(&stagelab_ds_force_stiction[0][0], &stagelab_ds_force_sliding[0][0], w, &Tf[0][0], 9);\n"
        "    for (int k = 0; k < 5; ++k) {\n"
        "        for (int i = 0; i < 3; ++i) { nu[i] = 0; for (int j = 0; j < 3; ++j) nu[i] += Tm[i][j] * q[j]; }\n"
        "        fd[0] = stagelab_ds_sos_step(stagelab_ds_yaw_sos, st[0], STAGELAB_DS_YAW_NSEC, -nu[0]);\n"
        "        fd[1] = stagelab_ds_sos_step(stagelab_ds_pitch_sos, st[1], STAGELAB_DS_PITCH_NSEC, -nu[1]);\n"
        "        fd[2] = stagelab_ds_sos_step(stagelab_ds_translation_sos, st[2], STAGELAB_DS_TRANSLATION_NSEC, -nu[2]);\n"
        "        for (int i = 0; i < 3; ++i) { fr[i] = 0; for (int j = 0; j < 3; ++j) fr[i] += Tf[i][j] * fd[j]; }\n"
        "        printf(\"%.17g %.17g %.17g\\n\", fr[0], fr[1], fr[2]);\n"
        "    }\n    return 0;\n}\n"
    )
    exe = tmp_path / "main"
    r = subprocess.run(["gcc", *flags, "-o", str(exe), str(tmp_path / "main.c")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = np.array([[float(v) for v in ln.split()]
                    for ln in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()])
    m = doc["matrices"]
    Tm = 0.5 * (m["U_inv_stiction"] + m["U_inv_sliding"])  # gamma(T/2) = 1/2
    Tf = 0.5 * (m["force_stiction"] + m["force_sliding"])
    e = -(Tm @ np.array([1e-6, -2e-6, 3e-6]))
    fd = np.array([sps.sosfilt(doc["channels"][ch]["sos"], np.full(5, e[i]))
                   for i, ch in enumerate(("yaw", "pitch", "translation"))])
    ref = (Tf @ fd).T
    assert out.shape == (5, 3)
    assert out[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-300)  # the one-sample delay
    assert np.allclose(out, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("args,needle", [
    (["export", "--format", "xml", "--out", "{tmp}/x"], "expected --format json or c"),
    (["tune", "--pm", "120"], "phase margin"),
    (["tune", "--fc", "-5"], "positive crossover"),
    (["tune", "--fc", "80", "--pm", "89", "--on", "unit-mass"], "phase lead"),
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
    assert "crossover [Hz]" in text and "data:image/png;base64," in text


def test_loop_with_the_controller_file_of_the_nominal_plant_equals_the_nominal_table(app, tmp_path):
    from stagelab.dualstage.control.spec import read_controller, write_controller

    ctrl = write_controller(tmp_path / "table1.toml", read_controller("pechgraber2025"))
    runs = {}
    for name, extra in (("own", []), ("file", ["--controller", str(ctrl)])):
        out = tmp_path / f"{name}.json"
        r = CliRunner().invoke(app, ["dualstage", "loop", *extra, "--json", str(out)])
        assert r.exit_code == 0, r.output
        runs[name] = json.loads(out.read_text())
    assert {k: runs["file"][k] for k in runs["own"]} == runs["own"]
    # with a controller of its own also the coupled loop: each channel with the other two closed, MIMO modulus margin
    coupled = runs["file"]["coupled"]
    assert set(coupled) == {"stiction", "sliding"} and runs["file"]["controller"]["fixed_transforms"] is False
    for reg, v in coupled.items():
        assert 0 < v["modulus_margin"] <= min(m["modulus_margin"] for m in v["loop_at_a_time"].values()) + 1e-9
        for ch, m in v["loop_at_a_time"].items():
            assert m["crossover_hz"] == pytest.approx(runs["own"][reg][ch]["crossover_hz"], rel=0.05)
    out = tmp_path / "heavy.json"
    r = CliRunner().invoke(app, ["dualstage", "loop", "--set", "platform.m_p=11.376 kg", "--controller", str(ctrl),
                                 "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "its own transforms (not re-decoupled)" in " ".join(r.output.split())
    heavy = json.loads(out.read_text())
    assert heavy["stiction"]["translation"]["crossover_hz"] < runs["own"]["stiction"]["translation"]["crossover_hz"]
    r = CliRunner().invoke(app, ["dualstage", "loop", "--controller", str(tmp_path / "missing.toml")])
    assert r.exit_code != 0 and "does not exist" in r.output


def test_export_takes_the_controller_file(app, tmp_path):
    from stagelab.control import read_json
    from stagelab.dualstage.control.spec import read_controller, write_controller

    spec = read_controller("pechgraber2025")
    ctrl = write_controller(tmp_path / "c.toml", spec.with_channels(spec.channels, coarse_kp=900.0, fs=8000.0))
    out = tmp_path / "c.json"
    r = CliRunner().invoke(app, ["dualstage", "export", "--controller", str(ctrl), "--out", str(out)])
    assert r.exit_code == 0, r.output
    doc = read_json(out)
    assert doc["scalars"]["coarse_kp_rev_per_s_per_m"] == 900.0 and doc["fs_hz"] == 8000.0


def test_tune_meets_the_target_on_all_six_loops_and_writes_the_controller(app, tmp_path):
    out, ctrl = tmp_path / "tune.json", tmp_path / "tuned.toml"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "40", "--out", str(ctrl),
                                 "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    assert j["met"] is True and set(j["gains"]) == {"yaw", "pitch", "translation"}
    loops = j["loops"]
    assert set(loops) == {"stiction", "sliding", "mimo_stable"} and loops["mimo_stable"] is True
    for reg in ("stiction", "sliding"):
        for ch in ("yaw", "pitch", "translation"):
            d = loops[reg][ch]
            assert set(d) == {"crossover_hz", "phase_margin_deg", "gain_margin_db", "modulus_margin"}
            assert d["phase_margin_deg"] >= 40.0 and 80.0 * (1 - 1e-9) <= d["crossover_hz"] <= 100.0
    # the written controller file gives the same loop table
    lj = tmp_path / "loop.json"
    r = CliRunner().invoke(app, ["dualstage", "loop", "--controller", str(ctrl), "--json", str(lj)])
    assert r.exit_code == 0, r.output
    lj = json.loads(lj.read_text())
    assert {k: lj[k] for k in loops} == loops


def test_tune_that_cannot_meet_the_target_exits_3_with_the_best_worst_case(app, tmp_path):
    out = tmp_path / "tune.json"
    r = CliRunner().invoke(app, ["dualstage", "tune", "--fc", "80", "--pm", "75", "--regimes", "stiction",
                                 "--json", str(out)])
    assert r.exit_code == 3, r.output
    assert "NOT met" in r.output
    j = json.loads(out.read_text())
    assert j["met"] is False
    worst = min(g["worst_phase_margin_deg"] for g in j["gains"].values())
    assert worst < 75.0 and worst == pytest.approx(min(j["loops"]["stiction"][ch]["phase_margin_deg"]
                                                       for ch in j["gains"]), abs=1e-9)
