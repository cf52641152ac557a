"""The app's pages without a browser: their callbacks show the library's numbers and the CLI's errors."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pn = pytest.importorskip("panel", reason="the app needs Panel (pip install stagelab[app])")

#: Panel 1.9 announces renames for 2.0 (``name`` -> ``label``); the app keeps the 1.4+ spelling.
pytestmark = pytest.mark.filterwarnings("ignore:.*deprecated and will be removed in version 2.0:PendingDeprecationWarning")

from typer.testing import CliRunner  # noqa: E402

from stagelab.app import server  # noqa: E402
from stagelab.app.common import ErrorBoard, cli_number, cli_text, error_line, fmt  # noqa: E402
from stagelab.app.identify import IdentifyPage  # noqa: E402
from stagelab.app.lmstage import LMStagePage  # noqa: E402
from stagelab.app import loop as loop_module  # noqa: E402
from stagelab.app.loop import LoopPage  # noqa: E402
from stagelab.app.startup import free_port  # noqa: E402
from stagelab.cli import app as root  # noqa: E402
from stagelab.control import loop_margins  # noqa: E402
from stagelab.config import stage_text  # noqa: E402
from stagelab.control import read_json  # noqa: E402
from stagelab.dualstage import load as load_dual  # noqa: E402
from stagelab.dualstage.control.modal import MODE_NAMES  # noqa: E402
from stagelab.dualstage.control.spec import read_controller  # noqa: E402
from stagelab.dualstage.control.tuning import tune_control  # noqa: E402
from stagelab.dualstage.identify import simulate_record  # noqa: E402
from stagelab.dualstage.identify_experiment import step_experiment  # noqa: E402
from stagelab.dualstage.iodata import write_csv  # noqa: E402
from stagelab.errors import StageConfigError  # noqa: E402
from stagelab.lmstage import load, simulate  # noqa: E402
from stagelab.sysid.results import format_value  # noqa: E402


@pytest.fixture(scope="module")
def lm_page() -> LMStagePage:
    """The LM-stage page on a bundled [Cho2022] platform."""
    return LMStagePage("cho2022-no1")


@pytest.fixture(scope="module")
def loop_page() -> LoopPage:
    return LoopPage("pechgraber2025")


def test_error_line_reads_as_the_cli_prints_it():
    assert error_line(StageConfigError("expected a number, got 'x'", "--fo")) == "error: --fo: expected a number, got 'x'"
    assert error_line(ValueError("bad\nvalue")) == ("error: internal error (ValueError: bad value); this is a bug in "
                                                   "stagelab, please report it")
    assert fmt(0.55130879) == "0.5513" and fmt(float("nan")) == "-" and fmt(None) == "-"
    assert cli_text(["stagelab", "yaw", "my stage.toml"], notes=["n"]) == "stagelab yaw 'my stage.toml'\n# n"
    assert cli_number(0.7) == "0.7" and cli_number(4.0e4) == "40000" and float(cli_number(0.1 + 0.2)) == 0.1 + 0.2


def _shell(script: str, cwd) -> subprocess.CompletedProcess:
    """Run the lines of a command pane in bash, stopping at the first failing one."""
    run = subprocess.run(["bash", "-ec", script], cwd=cwd, capture_output=True, text=True, env=dict(os.environ),
                         timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    return run


def test_error_board_puts_an_error_beside_the_control_its_key_names():
    board = ErrorBoard({"--fo": "FO"}, ["FO", "CM"])
    board.show(StageConfigError("out of range", "--fo"))
    assert board.panes["FO"].visible and board.panes["FO"].text == "error: --fo: out of range"
    assert not board.panes["CM"].visible and not board.page.visible
    board.show(StageConfigError("no key"))
    assert board.page.visible and not board.panes["FO"].visible
    board.clear()
    assert board.last is None and not board.page.visible


def test_lmstage_fo_change_shows_the_converged_yaw_of_the_library(lm_page):
    lm_page.fo.value = 0.7
    expected = simulate(load("cho2022-no1").with_study(fo=0.7)).yaw * 1e6
    assert lm_page.displayed("yaw_urad") == f"{expected:.4g}"
    assert f'data-key="yaw_urad">{expected:.4g}<' in lm_page.numbers.object
    assert lm_page.cli.text == "stagelab yaw cho2022-no1 --fo 0.7"
    assert lm_page.map_yaw is not None and lm_page.map_yaw.shape == (7, 7)


def test_lmstage_out_of_range_fo_shows_the_cli_error_beside_fo(lm_page):
    lm_page.fo.value = 3.0
    assert lm_page.errors.panes["FO"].visible
    assert lm_page.errors.last.startswith("error: --fo: expected a force offset FO as a fraction in [-1, 1]")
    lm_page.fo.value = 0.8
    assert not lm_page.errors.panes["FO"].visible


@pytest.mark.parametrize("control, value, start", [
    ("PA", "5 kg", "error: --pa: "),  # the wrong unit
    ("damping", "1e300", "error: time step "),  # an error whose key names no control: beside the one changed
])
def test_lmstage_bad_pa_or_damping_shows_the_error_beside_it(lm_page, control, value, start):
    widget = {"PA": lm_page.pa, "damping": lm_page.damping}[control]
    widget.value = value
    assert lm_page.errors.panes[control].visible and lm_page.errors.last.startswith(start)
    widget.value = ""
    assert lm_page.errors.last is None


def test_lmstage_point_adds_its_abbe_error_and_the_cli_option(lm_page):
    lm_page.points.value = ["centre"]
    assert 'data-key="abbe_centre_um"' in lm_page.numbers.object
    assert lm_page.cli.text.endswith("--point centre")
    lm_page.points.value = []


def test_lmstage_command_pane_run_in_a_shell_prints_the_numbers_on_the_page(lm_page, tmp_path):
    lm_page.fo.value, lm_page.points.value = 0.7, ["centre"]
    _shell(lm_page.cli.text + " --json yaw.json", tmp_path)
    doc = json.loads((tmp_path / "yaw.json").read_text())
    for key, field in (("yaw_urad", "yaw_urad"), ("settling_ms", "settling_ms"), ("yaw_error_um", "yaw_error_um"),
                       ("abbe_cm_um", "abbe_error_cm_um"), ("peak_yaw_urad", "peak_yaw_urad")):
        assert lm_page.displayed(key) == fmt(doc[field]), key
    assert lm_page.displayed("abbe_centre_um") == fmt(doc["abbe_error_um"]["centre"])
    assert lm_page.displayed("fo_cm_cs") == "70 / 0 / 0"
    lm_page.points.value = []


def test_lmstage_malformed_stage_upload_shows_one_line_naming_the_file_and_the_page_goes_on(lm_page):
    for data, start in ((b"kind = 'lmstage'\n[platform\n", "error: bad.toml is not valid TOML: "),
                        (bytes(range(256)), "error: 'bad.toml' is a binary file")):
        lm_page.upload.filename = "bad.toml"
        lm_page.upload.value = data
        line = lm_page.errors.last
        assert lm_page.errors.panes["stage"].visible and line.startswith(start) and "\n" not in line
        assert "stagelab-app-" not in line  # the private upload folder is not shown
    lm_page.fo.value = 0.75
    assert lm_page.errors.last is None and lm_page.stage_arg == "cho2022-no1"


def test_loop_pid_gain_change_shows_the_phase_margin_of_loop_margins(loop_page):
    loop_page.kp.value = 4.0e4
    c = loop_page.ctrl.controllers[0]
    md = loop_page.ctrl.regime("stiction")
    m = loop_margins(lambda f: c.frequency_response(f) * md.channel_response(0, f), f_min=0.1, f_max=5000.0, n=20000)
    assert loop_page.displayed_pm("stiction", "yaw") == f"{m.phase_margin_deg:.4g}"
    assert f'data-key="pm_stiction_yaw">{m.phase_margin_deg:.4g}<' in loop_page.margins.object
    assert "stagelab dualstage loop pechgraber2025 --controller controller.toml\n" in loop_page.cli.text
    assert loop_page.sources["L"].data["f"].size > 100
    loop_page.kp.value = 5.6e4
    assert loop_page.cli.text.startswith("stagelab dualstage loop pechgraber2025\n")


def test_loop_gain_change_recomputes_only_that_channels_two_loops(loop_page):
    loop_page.kp.value = 5.0e4
    assert loop_page.timings["margins_loops"] == 2
    loop_page.kp.value = 5.6e4


def test_loop_controller_change_reuses_the_plant_built_for_the_stage(loop_page, monkeypatch):
    loop_page.kp.value = 5.0e4
    stiction, sliding = loop_page.ctrl.stiction, loop_page.ctrl.sliding
    built = []
    monkeypatch.setattr(loop_module, "build_control", lambda *args, **kw: built.append(args))
    loop_page.kp.value = 5.2e4
    loop_page.edit_notches(add=True)
    assert built == [] and loop_page.ctrl.stiction is stiction and loop_page.ctrl.sliding is sliding
    assert loop_page.ctrl.controllers[0].pid.kp == 5.2e4
    loop_page.edit_notches(remove=[len(loop_page.design.notches) - 1])
    loop_page.kp.value = 5.6e4


def test_loop_command_pane_run_in_a_shell_reproduces_the_table_and_the_downloads(loop_page, tmp_path):
    loop_page.kp.value = 4.0e4
    (tmp_path / "controller.toml").write_bytes(loop_page._controller_toml().getvalue())
    text = loop_page.cli.text
    assert text.startswith("# controller.toml: the 'controller file (.toml)' download\n")
    _shell("\n".join(line + " --json loop.json" if line.startswith("stagelab dualstage loop") else line
                      for line in text.splitlines()), tmp_path)
    doc = json.loads((tmp_path / "loop.json").read_text())
    for row in loop_page.analysis.rows():
        printed = doc[row["regime"]][row["channel"]]
        assert loop_page.displayed_pm(row["regime"], row["channel"]) == fmt(printed["phase_margin_deg"])
        assert fmt(row["crossover_hz"]) == fmt(printed["crossover_hz"])
    assert doc["mimo_stable"] == loop_page.analysis.all_mimo_stable
    assert (tmp_path / "controller.json").read_bytes() == loop_page._controller_json().getvalue()
    assert (tmp_path / "controller.h").read_bytes() == loop_page._controller_header().getvalue()
    loop_page.kp.value = 5.6e4
    assert loop_page.cli.text.startswith("stagelab dualstage loop pechgraber2025\n")


def test_loop_bad_values_show_their_error_beside_the_control(loop_page):
    loop_page.kp.value = 1e308  # finite, valid for a PID, but no loop response left
    assert loop_page.errors.panes["gains"].visible and loop_page.errors.last.startswith("error: loop: ")
    loop_page.kp.value = 5.6e4
    assert loop_page.errors.last is None
    loop_page.mode.value = "targets"
    loop_page.fc.value = None
    assert loop_page.errors.panes["target"].visible
    assert loop_page.errors.last == "error: --fc: expected a number, got an empty field"
    loop_page.fc.value = 80.0
    loop_page.mode.value = "gains"
    loop_page.static.value = "1e5 s"
    loop_page.run_simulation()
    assert loop_page.errors.panes["simulation"].visible and loop_page.errors.last.startswith(
        "error: --static: expected a static hold of at most 5 s on this page")
    loop_page.static.value = "0.3 s"


def test_loop_negative_gain_shows_the_pid_error_beside_the_gains(loop_page):
    loop_page.kd.value = -1.0
    assert loop_page.errors.panes["gains"].visible
    assert loop_page.errors.last.startswith("error: pid.kd: expected a non-negative number")
    loop_page.kd.value = 445.0


def test_loop_notch_table_add_remove_and_bad_depth(loop_page):
    n0 = len(loop_page.design.notches)
    loop_page.edit_notches(add=True)
    assert len(loop_page.design.notches) == n0 + 1
    loop_page.edit_notches(remove=[n0])
    assert len(loop_page.design.notches) == n0
    frame = loop_page.notch_table.value.copy()
    frame.loc[0, "depth"] = -1.0
    loop_page.notch_table.value = frame
    assert loop_page.errors.panes["notches"].visible and loop_page.errors.last.startswith("error: notches[0].depth: ")
    assert len(loop_page.design.notches) == n0  # the bad table is not taken


def test_loop_targets_tune_the_channel_and_downloads_are_the_export_document(loop_page, tmp_path):
    loop_page.mode.value = "targets"
    assert loop_page.design.pid.kp > 0 and loop_page.kp.disabled
    path = tmp_path / "controller.json"
    path.write_bytes(loop_page._controller_json().getvalue())
    doc = read_json(path)
    assert set(doc["channels"]) == {"yaw", "pitch", "translation"}
    assert b"stagelab_ds" in loop_page._controller_header().getvalue()
    toml = tmp_path / "controller.toml"
    toml.write_bytes(loop_page._controller_toml().getvalue())
    assert read_controller(toml).channels == loop_page.controllers()
    loop_page.mode.value = "gains"


def test_loop_target_change_retunes_its_channel_as_the_tune_command_and_keeps_the_others():
    page = LoopPage("pechgraber2025")
    page.discrete.value = True
    page.channel.value = "pitch"
    page.on.value = "sliding"
    others = {ch: page.designs[ch].pid for ch in ("yaw", "translation")}
    page.mode.value = "targets"
    page.fc.value = 70.0
    _, full = tune_control(70.0, page.pm.value, stage=page.stage, spec=page.spec, on="sliding",
                           notches=tuple(page.design.notches), fs=page.fs.value, delay=page.delay.value)
    assert page.design.pid == full["pitch"].pid
    assert {ch: page.designs[ch].pid for ch in others} == others


def test_loop_tune_line_of_one_target_writes_the_controller_of_the_download(tmp_path):
    page = LoopPage("pechgraber2025")
    for channel in MODE_NAMES:
        page.channel.value = channel
        page.mode.value = "targets"
    lines = page.cli.text.splitlines()
    assert lines[0] == "# controller.toml: the 'controller file (.toml)' download (or written by the tune line)"
    assert lines[1] == "stagelab dualstage tune pechgraber2025 --fc 80 --pm 40 --on stiction --out controller.toml"
    _shell(lines[1], tmp_path)
    (tmp_path / "download.toml").write_bytes(page._controller_toml().getvalue())
    tuned, downloaded = read_controller(tmp_path / "controller.toml"), read_controller(tmp_path / "download.toml")
    assert tuned.channels == downloaded.channels == page.controllers()
    assert tuned.fs == downloaded.fs


@pytest.fixture(scope="module")
def record_csv(tmp_path_factory) -> Path:
    """A record as a user uploads it: the 0.5 s step sequence through the stiction model, 1 nm noise, as CSV."""
    stage = load_dual("pechgraber2025")
    path = tmp_path_factory.mktemp("record") / "record.csv"
    return write_csv(simulate_record(stage, step_experiment(stage, step_duration=0.5).record, noise=1e-9, seed=0), path)


def _estimate(html: str, name: str) -> tuple[str, str]:
    """Value and std of ``name`` as the estimates table shows them."""
    return re.search(rf"<tr><td>{name}</td><td>([^<]*)</td><td>([^<]*)</td>", html).groups()


def test_identify_fit_of_an_uploaded_record_shows_the_estimates_of_dualstage_identify(record_csv, tmp_path):
    page = IdentifyPage()
    page.upload.filename = "record.csv"
    page.upload.value = record_csv.read_bytes()
    assert page.errors.last is None and page.source.value == "upload"
    page.free.value = ["m_p", "k1"]
    page.run_fit()
    assert page.errors.last is None and [e.name for e in page.result.parameters] == ["m_p", "k1"]
    line = page.cli.text.splitlines()[-1]
    assert line == "stagelab dualstage identify record.csv --stage pechgraber2025 --free m_p,k1 --stage-out identified.toml"
    shutil.copy(record_csv, tmp_path / "record.csv")
    _shell(line + " --json fit.json", tmp_path)
    printed = json.loads((tmp_path / "fit.json").read_text())["parameters"]
    for name in ("m_p", "k1"):
        p = printed[name]
        assert _estimate(page.estimates.object, name) == (format_value(p["value"], p["std"]), f"{p['std']:.3g}")
    download = tmp_path / "download.toml"
    download.write_text(page._identified_toml().getvalue(), encoding="utf-8")
    assert download.read_text(encoding="utf-8") == (tmp_path / "identified.toml").read_text(encoding="utf-8")
    identified = load_dual(download)
    for name in ("m_p", "k1"):
        assert getattr(identified, name) == pytest.approx(page.result.value(name), rel=1e-9)


def test_identify_malformed_csv_shows_one_line_error_beside_the_upload():
    page = IdentifyPage()
    page.read_upload(b"t [s],F_a [N]\n0,1\nfoo,bar\n", "bad.csv")
    line = page.errors.last
    assert page.errors.panes["upload"].visible and "\n" not in line
    assert line.startswith("error: bad.csv, line 3") and "'foo'" in line
    assert page.record is None


def test_identify_binary_and_wrong_column_uploads_show_the_readers_line():
    page = IdentifyPage()
    page.read_upload(bytes(range(256)) * 4, "bin.csv")
    assert page.errors.last == "error: 'bin.csv' is a binary file (a NUL byte on line 1); expected a CSV record (text)"
    page.read_upload(b"a,b,c\n1,2,3\n", "cols.csv")
    assert page.errors.panes["upload"].visible
    assert page.errors.last.startswith("error: a: cols.csv, line 1: unknown column 'a'")
    page.seed.value = -1
    page.run_fit()
    assert page.errors.panes["simulated"].visible
    assert page.errors.last == "error: --seed: expected a non-negative integer seed, received -1"


def test_identify_fit_on_a_short_simulated_record_reports_estimates_and_the_stage():
    page = IdentifyPage()
    page.step.value, page.free.value = "0.5 s", ["m_p", "k1"]
    page.run_fit()
    assert page.errors.last is None and page.result is not None
    assert abs(page.result.value("m_p") - 7.9) < 1e-3
    assert "IdentificationResult" in page.estimates.object and 'data-key="nrmse_y1"' in page.estimates.object
    assert 'name = "pechgraber2025-identified"' in page._identified_toml().getvalue()
    assert "--free m_p,k1" in page.cli.text and "--step '0.5 s'" in page.cli.text


@pytest.fixture
def stage_files(tmp_path) -> Path:
    """Stage files the app refuses: malformed TOML, a required key missing, an LM stage labelled dual-stage."""
    lm_text = stage_text("cho2022-no1")
    (tmp_path / "bad.toml").write_text("kind = 'lmstage'\n[platform\n", encoding="utf-8")
    (tmp_path / "partial.toml").write_text("kind = 'lmstage'\nname = 'x'\n[platform]\nmass = 1\n", encoding="utf-8")
    (tmp_path / "lm-as-dual.toml").write_text(re.sub(r"(?m)^kind = .*$", 'kind = "dualstage"', lm_text),
                                              encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize("args, line", [
    (["BADSTAGE"], "error: stage: unknown stage 'BADSTAGE'; bundled: "),
    (["missing.toml"], "error: stage: stage file 'missing.toml' does not exist"),
    (["bad.toml"], "error: bad.toml is not valid TOML: Expected ']'"),
    (["partial.toml"], "error: platform.length: missing required key"),
    (["lm-as-dual.toml"], "error: drive: unknown key(s) 'drive'"),
    (["--port", "70000"], "error: --port: expected a TCP port in 0..65535, received 70000"),
    (["--port", "abc"], "error: --port: expected an integer, got 'abc'"),
    (["--port", "IN_USE"], "error: --port: port IN_USE on 127.0.0.1 is in use (another server listens on it)"),
], ids=["unknown-name", "missing-file", "malformed-toml", "missing-key", "wrong-kind", "port-out-of-range",
        "port-not-a-number", "port-in-use"])
def test_cli_app_refuses_a_bad_stage_or_port_in_one_line_before_the_server_starts(stage_files, monkeypatch, args,
                                                                                   line):
    def no_server(*_args, **_kwargs):
        raise AssertionError("the server was started")

    monkeypatch.setattr(server, "serve", no_server)
    monkeypatch.chdir(stage_files)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        result = CliRunner().invoke(root, ["app", *[port if a == "IN_USE" else a for a in args], "--no-browser"])
    assert result.exit_code == 2, result.output
    output = result.output.strip()
    assert "\n" not in output and output.startswith(line.replace("IN_USE", port)), output


def test_cli_app_serves_the_pages_on_the_loopback_port():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-c", "from stagelab.cli import main; main()", "app", "--port", str(port),
                             "--no-browser"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, body = time.monotonic() + 300.0, ""
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    body = r.read().decode()
                break
            except OSError:
                time.sleep(0.5)
        assert proc.poll() is None, proc.stdout.read()
        assert all(f"/{route}" in body for route in ("lmstage", "loop", "identify"))
    finally:
        proc.terminate()
        proc.wait(timeout=30)
