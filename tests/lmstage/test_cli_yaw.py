"""`stagelab yaw STAGE ...`: JSON keys, plot, study options, errors."""

import json
import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.cli.lmstage import _quantity
from stagelab.config import stage_text
from stagelab.lmstage import YawModel, load, simulate
from stagelab.lmstage.studies import run_study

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
    assert data["inputs"]["damping_Nspmm"] == [10.0] * 4
    assert data["inputs"]["damping_simulated_Nspm"] == pytest.approx([10.0] * 4)  # numerics cho2022: N s/mm as N s/m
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
        (["cho2022-no4", "--pa", "10"], "--pa: expected a parallelism error |PA| <= 10 mm, got '10'"),
        (["cho2022-no4", "--fo", "5"], "--fo: expected a force offset FO as a fraction in [-1, 1]"),
        (["cho2022-no4", "--fo", "-3"], "got -3"),
        (["cho2022-no4", "--cm", "1.5"], "--cm: expected a centre of mass CM"),
        (["cho2022-no4", "--cs", "5"], "--cs: expected a centre of stiffness CS"),
        (["cho2022-no4", "--mu", "-0.1"], "--mu: expected a friction coefficient in [0, 1], got -0.1"),
        (["cho2022-no4", "--damping", "-5"], "--damping: expected a non-negative lateral damping"),
        (["cho2022-no4", "--damping", "nan"], "--damping: expected a finite quantity"),
        (["cho2022-no4", "--numerics", "fast"], "--numerics: expected one of accurate, cho2022, got 'fast'"),
        (["cho2022-no4", "--set", "platform.mass"], "is not of the form dotted.key=VALUE"),
        (["cho2022-no4", "--set", "nosuch.key=1"], "there is no 'nosuch'"),
        (["cho2022-no4", "--set", "rails[0].guide=HSR99"], "unknown guide model 'HSR99'"),
        # rich must not swallow bracketed text of the message as markup
        (["cho2022-no4", "--set", "platform.mass=97.5 furlongs"], "has dimension [length], expected a quantity in kg"),
    ],
)
def test_yaw_errors_are_one_line(args, words):
    res = runner.invoke(app, ["yaw", *args])
    assert res.exit_code == 2
    assert words in res.output
    assert "Traceback" not in res.output
    assert res.output.strip().count("\n") == 0, res.output  # one line
    assert "converged yaw" not in res.output  # failed before any computation


def test_yaw_servo_drive_from_the_stage_file(tmp_path):
    out = tmp_path / "servo.json"
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--set", "drive.mode=servo", "--set", "drive.bandwidth=50 Hz",
                              "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["inputs"]["drive_mode"] == "servo"
    assert data["inputs"]["servo_bandwidth_Hz"] == pytest.approx(50.0)
    assert "servo, bandwidth 50 Hz" in res.output


def test_yaw_abbe_error_at_named_points(tmp_path):
    out = tmp_path / "abbe.json"
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--set", "platform.points=[{name = 'probe', x = 0, y = '-0.2 m'}]",
                              "--point", "probe", "--point", "3", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    # drive line at y = 0.4 m: the probe is 0.6 m, block 3 is 0.9 m below it
    assert data["abbe_error_um"]["probe"] == pytest.approx(-0.6 * data["yaw_urad"])
    assert data["abbe_error_um"]["3"] == pytest.approx(-0.9 * data["yaw_urad"])
    assert "Abbe error at probe" in res.output
    bad = runner.invoke(app, ["yaw", "cho2022-no4", "--point", "nowhere"])
    assert bad.exit_code == 2 and "--point: unknown point 'nowhere'" in bad.output


def test_yaw_json_reports_pa_from_the_stage_file(tmp_path):
    """--pa and the file's rails[1].parallelism are the same input (Fig. 15) and the JSON says so."""
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert runner.invoke(app, ["yaw", "cho2022-no4", "--pa", "5 um", "--json", str(a)]).exit_code == 0
    assert runner.invoke(app, ["yaw", "cho2022-no4", "--set", "rails[1].parallelism=5 um", "--json", str(b)]).exit_code == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["inputs"]["pa_um"] == pytest.approx(5.0) and db["inputs"]["pa_um"] == pytest.approx(5.0)
    assert da["yaw_urad"] == pytest.approx(db["yaw_urad"], rel=1e-12)


def test_readme_quickstart_lmstage_commands(tmp_path, monkeypatch):
    """The `stagelab stage` / `stagelab yaw` lines of the README's quickstart run as written."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Quickstart\s+```bash\n(.*?)```", readme, re.S).group(1)
    lines = [ln.split("#")[0].strip() for ln in block.splitlines()]
    lines = [ln for ln in lines if ln.startswith(("stagelab stage", "stagelab yaw"))]
    assert any(ln.startswith("stagelab yaw my.toml") for ln in lines)
    monkeypatch.chdir(tmp_path)
    for line in lines:
        args = shlex.split(line)[1:]
        target = None
        if ">" in args:
            target = args[args.index(">") + 1]
            args = args[: args.index(">")]
        res = runner.invoke(app, args)
        assert res.exit_code == 0, (line, res.output)
        if target:
            Path(target).write_text(res.stdout)


def test_yaw_output_path_checked_before_computing(tmp_path):
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--json", str(tmp_path)])
    assert res.exit_code == 2 and "--json:" in res.output and "is a directory" in res.output
    assert "converged yaw" not in res.output and "Traceback" not in res.output
    (tmp_path / "ro").mkdir()
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--plot", str(tmp_path / "ro")])
    assert res.exit_code == 2 and "--plot:" in res.output
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--plot", "/proc/stagelab-yaw.png"])  # read-only even for root
    assert res.exit_code == 2 and "--plot: cannot write" in res.output and "converged yaw" not in res.output


def test_yaw_reads_a_stage_file_with_study_tables(tmp_path):
    """A stage file carrying [design] / [repeatability] (stagelab design / repeatability) runs in stagelab yaw."""
    path = tmp_path / "s.toml"
    path.write_text(stage_text("cho2022-no4") + '\n[design]\nbudget = "20 kg"\n\n[repeatability]\ncycles = 25\n')
    out, ref = tmp_path / "a.json", tmp_path / "b.json"
    res = runner.invoke(app, ["yaw", str(path), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "not used by the yaw model" in res.output and "design, repeatability" in res.output
    assert runner.invoke(app, ["yaw", "cho2022-no4", "--json", str(ref)]).exit_code == 0
    a, b = json.loads(out.read_text()), json.loads(ref.read_text())
    assert a["study_tables_not_used"] == ["design", "repeatability"] and b["study_tables_not_used"] == []
    assert a["yaw_urad"] == b["yaw_urad"] and a["settling_ms"] == b["settling_ms"]


def test_yaw_pa_model(tmp_path):
    """--pa-model paper (Table 9's reading, cho2022 only) vs the physical default; said in the JSON (request 7)."""
    out = {}
    for model in ("physical", "paper"):
        path = tmp_path / f"{model}.json"
        res = runner.invoke(app, ["yaw", "cho2022-no4", "--pa", "10 um", "--formulation", "cho2022",
                                  "--pa-model", model, "--json", str(path)])
        assert res.exit_code == 0, res.output
        out[model] = json.loads(path.read_text())
        assert out[model]["pa_model"] == model
    assert out["physical"]["pa_lever_arm_m"] is None and out["paper"]["pa_lever_arm_m"] == 1.0  # rails at +-0.5 m
    st = load("cho2022-no4").with_study(pa=10e-6)
    assert out["paper"]["yaw_urad"] == simulate(st, YawModel("cho2022", "paper", pa_lever_arm=1.0)).yaw * 1e6
    assert out["physical"]["yaw_urad"] == simulate(st, "cho2022").yaw * 1e6
    assert out["paper"]["yaw_urad"] != out["physical"]["yaw_urad"]
    # default: physical, in both formulations
    path = tmp_path / "default.json"
    assert runner.invoke(app, ["yaw", "cho2022-no4", "--pa", "10 um", "--formulation", "cho2022",
                               "--json", str(path)]).exit_code == 0
    default = json.loads(path.read_text())
    assert default["pa_model"] == "physical" and default["yaw_urad"] == out["physical"]["yaw_urad"]
    assert "Table 9's reading" in runner.invoke(
        app, ["yaw", "cho2022-no4", "--formulation", "cho2022", "--pa-model", "paper"]).output


@pytest.mark.parametrize("args, words", [
    (["--pa-model", "paper"], "--formulation cho2022"),  # newton-euler has no such reading
    (["--pa-model", "table9"], "physical, paper"),
])
def test_yaw_pa_model_errors(args, words):
    res = runner.invoke(app, ["yaw", "cho2022-no4", *args])
    assert res.exit_code == 2
    assert res.output.startswith("error: --pa-model:") and words in res.output


def test_yaw_pa_model_paper_equals_the_sweep_cell(tmp_path):
    """A `stagelab sweep --pa-model paper` cell has its single-run equivalent."""
    ds = run_study("cho2022-no4", ["pa=10um"], fixed={"fo": 0.8},
                   metrics=["yaw_urad"], progress=False, model=YawModel("cho2022", "paper")).to_dataset()
    path = tmp_path / "y.json"
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--fo", "0.8", "--pa", "1e-5", "--formulation", "cho2022",
                              "--pa-model", "paper", "--json", str(path)])
    assert res.exit_code == 0, res.output
    assert json.loads(path.read_text())["yaw_urad"] == float(ds.yaw_urad.values.ravel()[0])


@pytest.mark.parametrize("with_unit, bare", [("5um", "5e-6"), ("10um", "1e-5"), ("20 um", "2e-5")])
def test_yaw_pa_with_units_is_the_bare_number(tmp_path, with_unit, bare):
    """'5um' is 5e-06 exactly, not 4.9999999999999996e-06: the same run bit for bit."""
    assert _quantity(with_unit, "m", "--pa") == float(bare)
    assert _quantity("10 N*s/mm", "N*s/m", "--damping") == 1e4
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for path, pa in ((a, with_unit), (b, bare)):
        res = runner.invoke(app, ["yaw", "cho2022-no4", "--pa", pa, "--formulation", "cho2022", "--json", str(path)])
        assert res.exit_code == 0, res.output
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["yaw_urad"] == db["yaw_urad"] and da["inputs"]["pa_um"] == db["inputs"]["pa_um"]
