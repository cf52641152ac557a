"""CLI of the identification: experiment -> simulate-data -> identify (time), simulate-frf -> identify (freq)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.dualstage.iodata import FRD_CHANNELS
from stagelab.linear.frd import read_frd_csv
from stagelab.dualstage.iodata import read_record

runner = CliRunner()


def _ok(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return res


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("ident")
    _ok(["dualstage", "experiment", "--out", str(d / "steps.csv"), "--dt", "2 ms", "--step", "1.5 s", "--json", str(d / "exp.json")])
    exp = json.loads((d / "exp.json").read_text())
    assert exp["peak_cart_force_N"] <= 0.5 * exp["stiction_force_N"] + 1e-9
    _ok(["dualstage", "simulate-data", "--inputs", str(d / "steps.csv"), "--noise", "1 nm", "--seed", "4", "--out", str(d / "data.csv")])
    return d


def test_identify_time_domain_json_toml_plot(data):
    d = data
    res = _ok(["dualstage", "identify", str(d / "data.csv"), "--perturb", "0.3", "--seed", "2",
               "--json", str(d / "id.json"), "--plot", str(d / "fit.png"), "--stage-out", str(d / "id.toml")])
    assert "unidentifiable" in res.output and "y_g" in res.output
    js = json.loads((d / "id.json").read_text())
    assert set(js["parameters"]) == {"m_p", "J_xx", "J_zz", "x_g", "y_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3"}
    k1 = js["parameters"]["k1"]
    assert set(k1) >= {"value", "std", "unit", "initial"}
    assert abs(k1["value"] - 47200.0) < 3 * k1["std"]
    assert js["unidentifiable"] == ["y_g"]
    assert set(js["nrmse"]) == {"y1", "y2", "theta"}
    assert (d / "fit.png").stat().st_size > 10_000
    assert 'source = "identified"' in (d / "id.toml").read_text()


def test_identify_free_subset_and_freq_domain(data, tmp_path):
    d = data
    _ok(["dualstage", "identify", str(d / "data.csv"), "--free", "k1,k2,k3", "--json", str(tmp_path / "a.json"),
         "--stage-out", str(tmp_path / "a.toml")])
    js = json.loads((tmp_path / "a.json").read_text())
    assert list(js["parameters"]) == ["k1", "k2", "k3"]
    _ok(["dualstage", "simulate-frf", "--noise", "1 nm", "--seed", "1", "--periods", "3", "--out", str(tmp_path / "frf.csv")])
    _ok(["dualstage", "simulate-frf", "--noise", "1 nm", "--seed", "1", "--periods", "3", "--out", str(tmp_path / "frf.nc")])
    _ok(["dualstage", "identify", str(tmp_path / "frf.nc"), "--domain", "freq", "--free", "k1,k3",
         "--json", str(tmp_path / "nc.json"), "--stage-out", str(tmp_path / "nc.toml")])
    assert json.loads((tmp_path / "nc.json").read_text())["domain"] == "freq"
    _ok(["dualstage", "identify", str(tmp_path / "frf.csv"), "--domain", "freq", "--perturb", "0.3",
         "--json", str(tmp_path / "f.json"), "--plot", str(tmp_path / "f.png"), "--stage-out", str(tmp_path / "f.toml")])
    fj = json.loads((tmp_path / "f.json").read_text())
    assert fj["domain"] == "freq"
    assert abs(fj["parameters"]["k3"]["value"] - 92.0) < 3 * fj["parameters"]["k3"]["std"]


def test_identify_errors_are_one_line(data, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta\n0,0,0,0,0,0,0\n")
    res = runner.invoke(app, ["dualstage", "identify", str(bad)])
    assert res.exit_code == 2 and "has no units" in res.output
    res = runner.invoke(app, ["dualstage", "identify", str(data / "data.csv"), "--domain", "freq"])
    assert res.exit_code == 2 and "not frequency-response data" in res.output
    res = runner.invoke(app, ["dualstage", "identify", str(data / "data.csv"), "--free", "k9"])
    assert res.exit_code == 2 and "unknown parameter 'k9'" in res.output


def test_netcdf_record_round_trip(data, tmp_path):
    _ok(["dualstage", "simulate-data", "--inputs", str(data / "steps.csv"), "--out", str(tmp_path / "d.nc"), "--seed", "2"])
    _ok(["dualstage", "identify", str(tmp_path / "d.nc"), "--free", "k1,k3", "--json", str(tmp_path / "n.json"),
         "--stage-out", str(tmp_path / "n.toml")])
    js = json.loads((tmp_path / "n.json").read_text())
    assert abs(js["parameters"]["k3"]["value"] - 92.0) < 3 * js["parameters"]["k3"]["std"]


def test_decoupled_frf_fig8(tmp_path):
    """Fig. 8 workflow: FRF of the decoupled plant (nominal U of Eq. (27)), full and diagonal fits."""
    _ok(["dualstage", "simulate-frf", "--coordinates", "decoupled", "--periods", "4", "--seed", "3",
         "--out", str(tmp_path / "dec.csv")])
    frd = read_frd_csv(tmp_path / "dec.csv", FRD_CHANNELS)
    assert frd.output_transform is not None and frd.input_transform is not None and frd.std is not None
    for channels in ("all", "diagonal"):
        _ok(["dualstage", "identify", str(tmp_path / "dec.csv"), "--domain", "freq", "--channels", channels,
             "--free", "k1,k2,k3,d3", "--json", str(tmp_path / f"{channels}.json"),
             "--stage-out", str(tmp_path / f"{channels}.toml")])
        js = json.loads((tmp_path / f"{channels}.json").read_text())
        assert abs(js["parameters"]["k1"]["value"] - 47200.0) < 4 * js["parameters"]["k1"]["std"]
        assert len(js["nrmse"]) == (9 if channels == "all" else 3)


_H = "t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]\n"


@pytest.mark.parametrize("name, text, expected", [
    ("nonmono.csv", _H + "0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n0.0005,0,0,0,0,0,0\n", r"line 4 \(data row 2\): non-monotonic time"),
    ("cols.csv", _H + "0,0,0,0,0,0,0\n0.001,0,0,0,0,0\n", r"line 3 \(data row 1\): 6 fields, but the header \(line 1\) has 7"),
    ("units.csv", "t [s],F_a [N],F_b,F_c [N],y1 [um],y2 [um],theta [urad]\n0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n",
     r"column 'F_b' has no units"),
    ("nan.csv", _H + "0,0,0,0,0,0,0\n0.001,0,0,0,nan,0,0\n0.002,0,0,0,0,0,0\n", r"y1: NaN in data row 1"),
    ("nanin.csv", _H + "0,0,0,0,0,0,0\n0.001,0,nan,0,0,0,0\n0.002,0,0,0,0,0,0\n", r"line 3 \(data row 1\): input F_b is NaN"),
    ("nonuni.csv", _H + "0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n0.0025,0,0,0,0,0,0\n0.0035,0,0,0,0,0,0\n",
     r"non-uniform sampling at data row 2"),
    ("dim.csv", "t [s],F_a [N],F_b [N],F_c [N],y1 [N],y2 [um],theta [urad]\n0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n",
     r"column 'y1' has unit \[N\], not a unit of m"),
])
def test_malformed_data_one_line_exit_2(tmp_path, name, text, expected):
    import re

    p = tmp_path / name
    p.write_text(text)
    res = runner.invoke(app, ["dualstage", "identify", str(p), "--stage-out", str(tmp_path / "o.toml")])
    assert res.exit_code == 2, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.output, res.output
    assert re.search(expected, res.output.replace("\n", "")), res.output
    assert not (tmp_path / "o.toml").exists()


def test_other_units_and_netcdf_attrs(data, tmp_path):
    """A record in mN, ms, nm, mrad (CSV) and in netCDF with units attributes (CF 'ms since ...' time too)
    gives the same estimates as the SI-logged one."""
    import numpy as np
    import xarray as xr

    rec = read_record(data / "data.csv")
    with open(tmp_path / "mixed.csv", "w") as fh:
        fh.write("t [ms],F_a [mN],F_b [mN],F_c [mN],y1 [um],y2 [nm],theta [mrad]\n")
        for k in range(rec.n_samples):
            u, y = rec.inputs[k] * 1e3, rec.outputs[k]
            fh.write(f"{rec.t[k] * 1e3:.9g},{u[0]:.15g},{u[1]:.15g},{u[2]:.15g},{y[0] * 1e6:.15g},{y[1] * 1e9:.15g},{y[2] * 1e3:.15g}\n")
    back = read_record(tmp_path / "mixed.csv")
    np.testing.assert_allclose(back.outputs, rec.outputs, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(back.inputs, rec.inputs, rtol=1e-12, atol=1e-15)
    ds = xr.Dataset({"F_a": ("time", rec.inputs[:, 0] * 1e3, {"units": "mN"}), "F_b": ("time", rec.inputs[:, 1], {"units": "N"}),
                     "F_c": ("time", rec.inputs[:, 2], {"units": "newton"}), "y1": ("time", rec.outputs[:, 0] * 1e6, {"units": "um"}),
                     "y2": ("time", rec.outputs[:, 1] * 1e6, {"units": "micrometer"}), "theta": ("time", rec.outputs[:, 2] * 1e6, {"units": "urad"})},
                    coords={"time": ("time", rec.t * 1e3, {"units": "milliseconds since 2026-12-12 00:00:00"})})
    ds.to_netcdf(tmp_path / "rec.nc", engine="h5netcdf")
    out = {}
    for f in ("mixed.csv", "rec.nc"):
        _ok(["dualstage", "identify", str(tmp_path / f), "--free", "k1,k3", "--json", str(tmp_path / f"{f}.json"),
             "--stage-out", str(tmp_path / f"{f}.toml")])
        out[f] = json.loads((tmp_path / f"{f}.json").read_text())["parameters"]
    for n in ("k1", "k3"):
        assert out["mixed.csv"][n]["value"] == pytest.approx(out["rec.nc"][n]["value"], rel=1e-8)
        assert abs(out["rec.nc"][n]["value"] - {"k1": 47200.0, "k3": 92.0}[n]) < 3 * out["rec.nc"][n]["std"]
    ds["y1"].attrs = {}
    ds.to_netcdf(tmp_path / "nounits.nc", engine="h5netcdf")
    res = runner.invoke(app, ["dualstage", "identify", str(tmp_path / "nounits.nc")])
    assert res.exit_code == 2 and "variable 'y1' has no 'units' attribute" in res.output


def test_free_errors_name_the_problem(data):
    res = runner.invoke(app, ["dualstage", "identify", str(data / "data.csv"), "--free", "k1,kk"])
    assert res.exit_code == 2 and "unknown parameter 'kk'" in res.output and "free any of m_p, J_xx" in res.output
    res = runner.invoke(app, ["dualstage", "identify", str(data / "data.csv"), "--free", "J_yy"])
    assert res.exit_code == 2 and "nothing to estimate" in res.output and "J_yy does not enter the model outputs" in res.output
    assert len([ln for ln in res.output.splitlines() if ln.strip()]) == 1
    res = runner.invoke(app, ["dualstage", "identify", str(data / "data.csv"), "--free", "k1,k1"])
    assert res.exit_code == 2 and "repeat" in res.output


def test_identify_json_says_what_is_conditional(data, tmp_path):
    """All twelve freed from 30 % off: y_g held (unidentifiable), J_xx and J_zz given the held y_g, their sums reported."""
    _ok(["dualstage", "identify", str(data / "data.csv"), "--perturb", "0.3", "--seed", "5", "--json", str(tmp_path / "c.json"),
         "--stage-out", str(tmp_path / "c.toml")])
    js = json.loads((tmp_path / "c.json").read_text())
    assert js["unidentifiable"] == ["y_g"] and js["parameters"]["y_g"]["estimated"] is False
    assert js["parameters"]["J_xx"]["conditional_on"] == ["y_g"] and js["parameters"]["J_zz"]["conditional_on"] == ["y_g"]
    m_p, y_g = 7.9, -3.4e-3
    for J, true in (("J_xx", 0.13), ("J_zz", 0.215)):
        c = js["identifiable_combinations"][f"{J} + m_p*y_g**2"]
        assert abs(c["value"] - (true + m_p * y_g**2)) < 3 * c["std"], (J, c)
    assert "given the held y_g" in (tmp_path / "c.toml").read_text()
