"""A fit that failed, or would start outside the parameters' bounds, writes nothing and replaces nothing."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from typer.testing import CliRunner

from stagelab import sysid
from stagelab.cli import app
from stagelab.dualstage import identify as idf
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.identify_nonlinear import simulate_record_nonlinear
from stagelab.dualstage.iodata import IORecord, read_record, write_csv
from stagelab.errors import FitError, StageConfigError
from stagelab.sysid.leastsq import check_start
from stagelab.sysid.results import MIN_FIT_PERCENT

runner = CliRunner()
STAGE = "pechgraber2025"


@pytest.fixture(scope="module")
def record():
    exp = step_experiment(STAGE, dt=4e-3, step_duration=1.0)
    return idf.simulate_record(STAGE, exp.record, noise=1e-9, seed=3)


@pytest.fixture(scope="module")
def csv(record, tmp_path_factory):
    path = tmp_path_factory.mktemp("refusals") / "data.csv"
    write_csv(record, path)
    return path


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_error_line(res, code=2):
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    return errors[0]


# --- the Python API -----------------------------------------------------------------------
def test_start_value_outside_bounds_is_refused_before_the_fit(record):
    model = idf.stiction_model(STAGE)
    with pytest.raises(StageConfigError, match=r"start value k1 = -47200 N/m is outside its bounds: expected > 0 N/m"):
        sysid.fit_time_domain(model, record, ["k1"], {"k1": -47200.0})
    with pytest.raises(StageConfigError, match=r"d2 = -0.5 N\*m\*s/rad .* expected >= 0 N\*m\*s/rad"):
        check_start(model, model.vector({"d2": -0.5}), ["d2"])
    check_start(model, model.vector({"d1": -3.0}), ["d1"])  # d1 may be negative (Table 1)
    with pytest.raises(StageConfigError, match="between 1 and 2 N/m"):
        check_start(model, model.vector({"k1": 5.0}), ["k1"], {"k1": (1.0, 2.0)})


def test_result_says_whether_it_converged_and_writing_refuses_a_failed_one(record):
    model = idf.stiction_model(STAGE)
    stopped = sysid.fit_time_domain(model, record, ["k1"], {"k1": 30000.0}, max_nfev=1, horizons=(), start="initial")
    assert stopped.converged is False and "NOT converged" in repr(stopped)
    assert stopped.failure().startswith("the fit did not converge")
    with pytest.raises(FitError, match="did not converge"):
        idf.identified_stage_toml(STAGE, stopped)
    good = sysid.fit_time_domain(model, record, ["k1"])
    assert good.converged and good.failure() is None
    assert min(good.fit_percent.values()) > MIN_FIT_PERCENT
    with pytest.raises(FitError, match=r"below the threshold of 99.99999 %: y1 "):
        idf.identified_stage_toml(STAGE, good, min_fit=99.99999)
    assert 'source = "identified"' in idf.identified_stage_toml(STAGE, good)


# --- the command line ----------------------------------------------------------------------
def test_cli_start_values_outside_bounds_exit_2_and_keep_files(csv, tmp_path):
    out = tmp_path / "kept.toml"
    out.write_text("# an earlier result\n")
    before = _digest(out)
    for args, expected in [
        (["--perturb", "-2"], "--perturb: start value m_p = -7.9 kg is outside its bounds: expected > 0 kg"),
        (["--perturb", "1.5"], "--perturb: start value k1 = -23600 N/m is outside its bounds: expected > 0 N/m (the stage's 47200 N/m perturbed by 1.5)"),
        (["--start", "k3=-5 N*m/rad"], "--start: start value k3 = -5 N*m/rad is outside its bounds: expected > 0 N*m/rad (given as 'k3=-5 N*m/rad')"),
        (["--start", "kz=5"], "--start: unknown parameter 'kz'"),
        (["--free", "k1", "--start", "k2=5 N*m/rad"], "--start: not a free parameter 'k2' in 'k2=5 N*m/rad'; the fit estimates k1"),
        (["--seed", "3"], "--seed: 3 has no effect without --perturb"),
        (["--channels", "diagonal"], "--channels: 'diagonal' applies to frequency-response data only"),
        (["--min-fit", "120"], "--min-fit: expected a fit in percent up to 100, got 120"),
    ]:
        res = runner.invoke(app, ["dualstage", "identify", str(csv), "--stage-out", str(out), *args])
        assert expected in _one_error_line(res), (args, res.output)
        assert _digest(out) == before


def test_cli_default_stage_out_is_not_replaced_without_force(csv):
    default = csv.with_name("data.identified.toml")
    default.write_text("# a good earlier result\n")
    before = _digest(default)
    res = runner.invoke(app, ["dualstage", "identify", str(csv), "--free", "k1"])
    line = _one_error_line(res)
    assert "--stage-out: 'data.identified.toml'" not in line and "exists (an earlier result); pass --force" in line
    assert _digest(default) == before
    res = runner.invoke(app, ["dualstage", "identify", str(csv), "--free", "k1", "--force"])
    assert res.exit_code == 0, res.output
    assert 'source = "identified"' in default.read_text()
    default.unlink()


def test_cli_fit_below_threshold_exits_3_and_writes_nothing(csv, tmp_path):
    out, js = tmp_path / "o.toml", tmp_path / "o.json"
    res = runner.invoke(app, ["dualstage", "identify", str(csv), "--free", "k1", "--min-fit", "99.99999",
                              "--stage-out", str(out), "--json", str(js)])
    line = _one_error_line(res, code=3)
    assert "below the threshold of 99.99999 %" in line and "nothing written (exit code 3)" in line
    assert not out.exists() and not js.exists()


# --- resampling and noise levels -------------------------------------------------------------
def _every_7th_missing(record, keep_steps=False):
    keep = np.arange(record.n_samples) % 7 != 6
    if keep_steps:  # the samples around each input step stay: when the inputs change is then in the file
        change = np.flatnonzero(np.any(np.diff(record.inputs, axis=0) != 0, axis=1))
        keep[np.clip(np.concatenate([change - 1, change, change + 1, change + 2]), 0, record.n_samples - 1)] = True
    return IORecord(record.t[keep], record.inputs[keep], record.outputs[keep])


def test_resampling_refuses_a_record_whose_inputs_change_in_a_missing_stretch(record):
    with pytest.raises(StageConfigError, match=r"^resample: the inputs change inside \d+ stretch\(es\) of missing "
                                               r"samples \(at t = .*\): when they change is not in the file"):
        _every_7th_missing(record).resampled(gaps=True)


def test_resampling_says_how_many_samples_it_fills_in(record):
    gappy = _every_7th_missing(record, keep_steps=True)
    filled = gappy.resampled(gaps=True)
    assert filled.dt == pytest.approx(record.dt, rel=1e-12)  # the median step: the samples present stay where they are
    assert filled.n_samples == record.n_samples
    missing = record.n_samples - gappy.n_samples
    assert filled.warnings == (f"resampling changes what the fit sees: {missing} of {record.n_samples} samples on the "
                               f"4 ms grid have no sample in the file: inputs held there, outputs left out of the fit "
                               f"(NaN gaps, not interpolated); the file has {gappy.n_samples} samples with steps of 4 to "
                               f"8 ms",)
    assert int(np.isnan(filled.outputs[:, 0]).sum()) == missing  # the fit sees measured outputs only
    assert record.resampled().warnings == ()  # a uniform record is unchanged
    fit = sysid.fit_time_domain(idf.stiction_model(STAGE), filled, ["k1"])
    assert fit.warnings[0] == filled.warnings[0]
    exact = sysid.fit_time_domain(idf.stiction_model(STAGE), record, ["k1"])
    assert fit.parameters[0].value == pytest.approx(exact.parameters[0].value, rel=1e-3)  # the gaps bias nothing


def test_negative_noise_levels_are_refused(record):
    with pytest.raises(StageConfigError, match=r"noise: expected a non-negative noise level"):
        idf.simulate_record(STAGE, record, noise=-1e-9)
    with pytest.raises(StageConfigError, match=r"noise: expected a non-negative noise level"):
        simulate_record_nonlinear(STAGE, record, noise=-1e-9)


def test_cli_negative_noise_bad_prefix_and_resampling_warning(csv, tmp_path):
    inputs = tmp_path / "in.csv"
    write_csv(_every_7th_missing(read_record(csv)), inputs)
    for args in (["simulate-data", "--inputs", str(csv)], ["simulate-frf"]):
        out = tmp_path / "n.csv"
        res = runner.invoke(app, ["dualstage", *args, "--noise", "-1 nm", "--out", str(out)])
        assert "--noise: expected a non-negative noise level (a standard deviation), got '-1 nm'" in _one_error_line(res)
        assert not out.exists()
    res = runner.invoke(app, ["dualstage", "simulate-data", "--inputs", str(csv), "--noise", "0 nm", "--seed", "4",
                              "--out", str(tmp_path / "z.csv")])
    assert "--seed: 4 has no effect without sensor noise" in _one_error_line(res)
    res = runner.invoke(app, ["dualstage", "simulate", "--static", "1 s", "--no-disturbances", "--seed", "3"])
    assert "--seed: 3 has no effect with --no-disturbances" in _one_error_line(res)
    res = runner.invoke(app, ["dualstage", "export", "--format", "c", "--out", str(tmp_path / "c.h"), "--prefix", "9-lives"])
    assert "expected a C identifier" in _one_error_line(res) and not (tmp_path / "c.h").exists()
    res = runner.invoke(app, ["dualstage", "simulate-data", "--inputs", str(inputs), "--resample",
                              "--out", str(tmp_path / "r.csv")])
    assert res.exit_code == 0, res.output
    warnings = [ln for ln in res.output.splitlines() if ln.startswith("warning: resampling changes what the fit sees")]
    assert len(warnings) == 1 and "have no sample in the file and are filled in" in warnings[0]
