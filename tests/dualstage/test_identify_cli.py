"""CLI of the identification: experiment -> simulate-data -> identify (time), simulate-frf -> identify (freq)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from stagelab.cli import app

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
    from stagelab.dualstage.iodata import read_frd_csv

    _ok(["dualstage", "simulate-frf", "--coordinates", "decoupled", "--periods", "4", "--seed", "3",
         "--out", str(tmp_path / "dec.csv")])
    frd = read_frd_csv(tmp_path / "dec.csv")
    assert frd.output_transform is not None and frd.input_transform is not None and frd.std is not None
    for channels in ("all", "diagonal"):
        _ok(["dualstage", "identify", str(tmp_path / "dec.csv"), "--domain", "freq", "--channels", channels,
             "--free", "k1,k2,k3,d3", "--json", str(tmp_path / f"{channels}.json"),
             "--stage-out", str(tmp_path / f"{channels}.toml")])
        js = json.loads((tmp_path / f"{channels}.json").read_text())
        assert abs(js["parameters"]["k1"]["value"] - 47200.0) < 4 * js["parameters"]["k1"]["std"]
        assert len(js["nrmse"]) == (9 if channels == "all" else 3)
