"""``--html DIR`` on the LM-guide commands writes a report with the command's numbers.

One small run per command (the No.4 platform; a 2 x 2 sweep; the x stage design with
one guide combination; a short repeatability run).
"""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from stagelab.cli import app

runner = CliRunner()


def _report(tmp_path, args):
    out = tmp_path / "report"
    result = runner.invoke(app, [*args, "--html", str(out)])
    assert result.exit_code == 0, result.output
    text = (out / "index.html").read_text(encoding="utf-8")
    assert "Stage files" in text and 'class="prov prov-paper">paper<' in text
    assert "Errata that apply" in text and "[Cho2022]" in text
    return text


def test_yaw_html(tmp_path):
    text = _report(tmp_path, ["yaw", "cho2022-no4", "--fo", "0.8"])
    assert "converged yaw" in text and re.search(r"<td class=\"num\">6\.11\d*</td><td>urad</td>", text)
    assert text.count('<img src="data:image/png;base64,') == 1  # drawn even without --plot


def test_sweep_html(tmp_path):
    text = _report(tmp_path, ["sweep", "cho2022-no4", "--grid", "cm=0,0.8", "--grid", "cs=0,1", "--fo", "0.8",
                              "--out", str(tmp_path / "s.nc"), "--no-progress"])
    assert "yaw_urad" in text and text.count("data:image/png;base64,") == 1


def test_design_html(tmp_path):
    text = _report(tmp_path, ["design", "cho2022-xstage", "--budget", "20 kg", "--guides", "rail1=HSR35L",
                              "--guides", "rail2=simply_supported", "--out", str(tmp_path / "d.toml")])
    assert "yaw_error_um" in text and "cho2022-xstage-design" in text


def test_repeatability_html(tmp_path):
    text = _report(tmp_path, ["repeatability", "cho2022-xstage", "--cycles", "3", "--points", "3", "--seed", "4"])
    assert "sigma x [um]" in text and "seed = 4" in text


def test_simulate_data_and_frf_html(tmp_path):
    steps = tmp_path / "steps.csv"
    assert runner.invoke(app, ["dualstage", "experiment", "--out", str(steps)]).exit_code == 0
    for args, word in (
        (["dualstage", "simulate-data", "--inputs", str(steps), "--out", str(tmp_path / "d.csv"), "--seed", "3"], "samples"),
        (["dualstage", "simulate-frf", "--out", str(tmp_path / "f.csv"), "--seed", "3", "--periods", "2"], "lines"),
    ):
        out = tmp_path / args[1]
        result = runner.invoke(app, [*args, "--html", str(out)])
        assert result.exit_code == 0, result.output
        text = (out / "index.html").read_text(encoding="utf-8")
        assert word in text and "not a" in text and "seed = 3" in text and "[Pechgraber2025]" in text
