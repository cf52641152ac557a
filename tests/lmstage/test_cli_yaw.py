"""`stagelab yaw STAGE ...`: JSON keys, plot, study options, errors."""

import json

import pytest
from typer.testing import CliRunner

from stagelab.cli import app

runner = CliRunner()


def test_yaw_json_and_plot(tmp_path):
    out = tmp_path / "yaw.json"
    png = tmp_path / "yaw.png"
    res = runner.invoke(
        app,
        ["yaw", "cho2022-no4", "--fo", "0.8", "--cm", "0.2", "--cs", "0.4", "--pa", "5 um", "--mu", "0.02",
         "--damping", "10 N*s/mm", "--formulation", "cho2022", "--numerics", "cho2022", "--json", str(out),
         "--plot", str(png)],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    for key in ("yaw_urad", "settling_ms", "yaw_error_um", "formulation", "numerics", "inputs"):
        assert key in data
    assert data["formulation"] == "cho2022" and data["numerics"] == "cho2022"
    assert data["inputs"]["cs"] == pytest.approx(0.4) and data["inputs"]["pa_um"] == pytest.approx(5.0)
    assert data["yaw_error_um"] == pytest.approx(data["yaw_urad"] * 1.0)  # w = 1 m
    assert png.stat().st_size > 10_000
    assert "converged yaw" in res.output


def test_yaw_default_is_newton_euler_and_cm_fo_gives_zero(tmp_path):
    out = tmp_path / "y.json"
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--cm", "0.8", "--mu", "0", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["formulation"] == "newton-euler" and data["numerics"] == "accurate"
    assert abs(data["yaw_urad"]) < 1e-6


@pytest.mark.parametrize(
    "args,words",
    [
        (["cho2022-no9"], "bundled"),
        (["cho2022-no4", "--set", "platform.mass=-1"], "platform.mass"),
        (["cho2022-no4", "--formulation", "euler"], "--formulation"),
        (["cho2022-no4", "--pa", "5 parsec"], "pa"),
        (["cho2022-no4", "--pa", "5 kg"], "--pa"),
        # rich must not swallow bracketed text of the message as markup
        (["cho2022-no4", "--set", "platform.mass=97.5 furlongs"], "has dimension [length], expected a quantity in kg"),
    ],
)
def test_yaw_errors_are_one_line(args, words):
    res = runner.invoke(app, ["yaw", *args])
    assert res.exit_code == 2
    assert words in res.output
