"""CLI and disturbance-model tests of the dual-stage simulation."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.cli.dualstage_simulate import figure_status, parse_case, parse_cases, parse_seeds
from stagelab.config import load_stage
from stagelab.dualstage.sim._calibration import CALIBRATED
from stagelab.dualstage.sim.disturbances import (
    DisturbanceSet,
    FrameVibration,
    SpindleForces,
    default_disturbances,
    from_stage_document,
)
from stagelab.dualstage.sim.result import summary
from stagelab.dualstage.sim.settings import SimCase
from stagelab.dualstage.sim.simulate import load_disturbances
from stagelab.errors import StageConfigError
from stagelab.plots.dualstage import _disturbance_label

runner = CliRunner()


def test_cli_static_json_and_netcdf(tmp_path):
    jp = tmp_path / "s.json"
    nc = tmp_path / "s.nc"
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "0.3s", "--seed", "2", "--json", str(jp),
                              "--out", str(nc), "--no-progress"])
    assert res.exit_code == 0, res.output
    data = json.loads(jp.read_text())
    for key in ("eps_m_rms_um", "eps_m_abs_rms_um", "static_rms_nm", "peak_error_um", "steps", "wall_s", "seed"):
        assert key in data
    assert data["seed"] == 2 and data["steps"] == 5001
    assert 10 < data["static_rms_nm"] < 1000
    assert data["status"]["static_rms_nm"] == "calibrated"  # matched by calibration, not predicted
    assert data["status"]["eps_m_abs_rms_um"] == "predicted"
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        assert ds.attrs["seed"] == 2
        assert "eps_m" in ds and ds.sizes["t"] == 5001
        s = summary(ds)  # the file holds the run the JSON was computed from, bit for bit
        assert s["eps_m_rms"] * 1e6 == data["eps_m_rms_um"] and s["peak_abs"] * 1e6 == data["peak_error_um"]
        assert ds.y1.attrs["units"] == "m" and ds.t.attrs["units"] == "s"


def test_cli_requires_one_trajectory():
    res = runner.invoke(app, ["dualstage", "simulate", "--no-progress"])
    assert res.exit_code == 2
    assert "exactly one" in res.output


def test_cli_steps_plot(tmp_path):
    jp = tmp_path / "st.json"
    png = tmp_path / "st.png"
    res = runner.invoke(app, ["dualstage", "simulate", "--steps", "--no-disturbances", "--json", str(jp),
                              "--plot", str(png), "--no-progress"])
    assert res.exit_code == 0, res.output
    data = json.loads(jp.read_text())
    assert data["step_error_max_pct"] < 2.5  # [Pechgraber2025] Fig. 10 (predicted, undisturbed)
    assert set(data["status"].values()) == {"predicted"}
    assert png.stat().st_size > 1000


def test_cli_bad_velocity_unit():
    res = runner.invoke(app, ["dualstage", "simulate", "--velocity", "10 kg", "--no-progress"])
    assert res.exit_code == 2


def test_cli_seeds_batch_rows_equal_single_runs(tmp_path):
    jb, js = tmp_path / "b.json", tmp_path / "s.json"
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "0.02s", "--seeds", "1:3", "--json", str(jb),
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    runs = json.loads(jb.read_text())["runs"]
    assert [r["seed"] for r in runs] == [1, 2] and all(r["stopped"] == "" for r in runs)
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "0.02s", "--seed", "2", "--json", str(js),
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    single = json.loads(js.read_text())
    for key in ("eps_m_rms_um", "eps_m_abs_rms_um", "peak_error_um", "static_rms_nm", "status"):
        assert runs[1][key] == single[key]


def test_batch_cases_are_velocities_times_seeds():
    cases = parse_cases(None, "10mm/s,0.05 m/s", None, False, "dual", False, 0, "0,4")
    assert [(c.velocity_mm_s, c.seed) for c in cases] == [(10.0, 0), (10.0, 4), (50.0, 0), (50.0, 4)]
    assert parse_seeds("2:5") == [2, 3, 4]
    for bad in ("5:2", "a,b", ""):
        with pytest.raises(StageConfigError) as exc:
            parse_seeds(bad)
        assert exc.value.key == "--seeds"
    with pytest.raises(StageConfigError) as exc:
        parse_cases("10mm/s", "10mm/s", None, False, "dual", False, 0, None)
    assert exc.value.key == "trajectory"


def test_cli_scheduler_and_plot_need_the_right_mode():
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "1s", "--scheduler", "tcp://x:1", "--no-progress"])
    assert res.exit_code == 2 and "--seeds" in res.output
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "1s", "--seeds", "0:2", "--plot", "x.png"])
    assert res.exit_code == 2 and "batch" in res.output


def test_default_disturbances_are_labelled():
    d = default_disturbances()
    src = d.sources()
    assert src["spindle"] == "calibrated" and src["interferometer_noise"] == "assumed"
    assert set(d.names) >= {"spindle", "frame", "actuator_noise", "interferometer_noise", "lead_error"}


def test_realization_seeded_and_shaped():
    d = default_disturbances({"frame": 1.0, "actuator_noise": 0.1, "spindle": 0.5})
    speed = np.full(20000, 0.01)
    a = d.realize(20000, 1e4, seed=1, speed=speed)
    b = d.realize(20000, 1e4, seed=1, speed=speed)
    c = d.realize(20000, 1e4, seed=2, speed=speed)
    assert np.array_equal(a.dgen, b.dgen) and not np.array_equal(a.dgen, c.dgen)
    assert a.nact.std() == pytest.approx(0.1, rel=0.03)
    # frame vibration: unit rms per source, gated off at standstill
    assert a.dgen[:, 1].std() == pytest.approx(1.0, rel=0.1)
    still = d.realize(1000, 1e4, seed=1, speed=np.zeros(1000))
    assert still.dgen.shape == (1, 5) and not np.any(still.dgen)
    assert a.spindle.shape == (4, 3)


def test_disturbance_validation():
    with pytest.raises(StageConfigError):
        SpindleForces("s", amplitude=-1.0)
    with pytest.raises(StageConfigError):
        FrameVibration("f", participation=((1.0, 2.0),))
    with pytest.raises(StageConfigError):
        DisturbanceSet((SpindleForces("a"), SpindleForces("a")))
    with pytest.raises(StageConfigError):
        SpindleForces("s", source="guessed")


def test_stage_table_parsing():
    class Doc:
        data = {"disturbances": {"source": "calibrated", "spindle": {"amplitude": "0.5 N"},
                                 "interferometer_noise": {"rms": "2 nm", "source": "assumed"}}}

    d = from_stage_document(Doc())
    assert d["spindle"].amplitude == pytest.approx(0.5)
    assert d["interferometer_noise"].rms == pytest.approx(2e-9)
    assert d["spindle"].source == "calibrated"

    class Bad:
        data = {"disturbances": {"spindel": {"amplitude": "0.5 N"}}}

    with pytest.raises(StageConfigError, match="unknown"):
        from_stage_document(Bad())


def test_bundled_stage_disturbances_match_calibration_module():
    d = load_disturbances(load_stage("pechgraber2025"))
    assert "calibrated" in d.label
    assert d["spindle"].amplitude == pytest.approx(CALIBRATED["spindle"], rel=1e-5)
    assert d["stepper"].amplitude == pytest.approx(CALIBRATED["stepper"], rel=1e-5)
    assert d["actuator_noise"].rms == pytest.approx(CALIBRATED["actuator_noise"], rel=1e-5)
    assert d["spindle"].source == "calibrated" and d["interferometer_noise"].source == "assumed"


def test_figure_status_labels_only_the_calibration_cases():
    pay = {"eps_m_rms_um": 7.5, "eps_m_abs_rms_um": 8.3, "peak_error_um": 20.0}
    assert figure_status(pay, "traverse", "dual", 10.0, True)["eps_m_rms_um"] == "calibrated"
    assert figure_status(pay, "traverse", "dual", 100.0, True)["eps_m_rms_um"] == "calibrated"
    assert figure_status(pay, "traverse", "dual", 10.0, True)["eps_m_abs_rms_um"] == "predicted"
    assert figure_status(pay, "traverse", "dual", 25.0, True)["eps_m_rms_um"] == "predicted"
    assert figure_status(pay, "traverse", "dual", 10.0, False)["eps_m_rms_um"] == "predicted"  # --no-disturbances
    sd = {"spindle_hp_rms_um": 38.0, "spindle_trend_um": 1000.0, "eps_m_rms_um": 540.0}
    st = figure_status(sd, "traverse", "spindle", 10.0, True)
    assert st["spindle_hp_rms_um"] == st["spindle_trend_um"] == "calibrated" and st["eps_m_rms_um"] == "predicted"


def test_figure_titles_name_the_disturbances():
    def run(label):
        return SimpleNamespace(attrs={"disturbances": label})

    assert _disturbance_label([run("none")]) == "no disturbances"
    assert _disturbance_label([run("stage file [disturbances] (calibrated)")]) == "disturbances calibrated"
    assert _disturbance_label([run("none"), run("default (calibrated)")]) == "custom disturbances"


def test_cli_options_become_one_validated_case():
    case = parse_case("10mm/s", None, False, "dual", False, 3)
    assert case == SimCase("traverse", velocity=case.velocity, mode="dual", disturbances=True, seed=3)
    assert case.velocity == pytest.approx(0.01)
    assert case.velocity_mm_s == pytest.approx(10.0)
    assert parse_case(None, "2 s", False, "spindle", True, 0).duration == 2.0
    assert parse_case(None, None, True, "dual", False, 0).trajectory == "steps"
    with pytest.raises(StageConfigError, match="exactly one"):
        parse_case("10mm/s", "1 s", False, "dual", False, 0)
    with pytest.raises(StageConfigError, match="dual-stage mode only"):
        parse_case(None, None, True, "spindle", False, 0)
    with pytest.raises(StageConfigError, match="'dual' or 'spindle'"):
        parse_case(None, "1 s", False, "triple", False, 0)


def test_simulation_case_rejects_inconsistent_fields():
    with pytest.raises(StageConfigError, match="velocity goes with trajectory 'traverse'"):
        SimCase("static", velocity=0.01, duration=1.0)
    with pytest.raises(StageConfigError, match="positive duration"):
        SimCase("static", duration=-1.0)
    with pytest.raises(StageConfigError, match="expected one of traverse, static, steps"):
        SimCase("circle")
