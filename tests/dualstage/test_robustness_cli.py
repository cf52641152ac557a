"""``stagelab dualstage robustness|sensitivity`` end to end, and the robustness run on a Dask LocalCluster."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from stagelab.dualstage.robustness import robustness
from stagelab.sweep import read_netcdf


def _run(*args):
    return subprocess.run(["stagelab", "dualstage", *args], capture_output=True, text=True, timeout=600)


def test_cli_writes_netcdf_json_and_plot(tmp_path):
    r = _run("robustness", "--uncertainty", "m_p=10%", "--uncertainty", "k1=20%", "--samples", "2", "--seed", "3",
             "--out", str(tmp_path / "r.nc"), "--json", str(tmp_path / "r.json"), "--plot", str(tmp_path / "r.png"),
             "--no-progress")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "r.json").read_text())
    assert s["samples"] == 2 and set(s["margins"]) == {"stiction", "sliding"}
    ds = read_netcdf(tmp_path / "r.nc")
    assert ds.sizes["sample"] == 2
    assert s["margins"]["stiction"]["yaw"]["phase_margin_deg"]["min"] == pytest.approx(
        float(ds["phase_margin_deg"].sel(regime="stiction", channel="yaw").min()))
    assert (tmp_path / "r.png").stat().st_size > 0


@pytest.mark.parametrize("args, words", [
    (["--uncertainty", "mass=10%", "--samples", "2"], "unknown parameter 'mass'"),
    (["--uncertainty", "m_p=-0.1", "--samples", "2"], "> 0"),
    (["--uncertainty", "m_p=1", "--samples", "2"], "below 1"),
    (["--uncertainty", "m_p=10%", "--samples", "0"], "at least 1 sample"),
])
def test_cli_bad_input_is_one_error_line_and_exit_2(args, words, tmp_path):
    r = _run("robustness", *args, "--json", str(tmp_path / "r.json"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0]
    assert not (tmp_path / "r.json").exists()


def test_cli_sensitivity_json_and_plot(tmp_path):
    r = _run("sensitivity", "--regime", "sliding", "--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png"))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["regime"] == "sliding" and s["channels"]["yaw"]["Ms"] > 1.0
    assert (tmp_path / "s.png").stat().st_size > 0


def test_local_cluster_gives_the_same_numbers_as_in_process():
    distributed = pytest.importorskip("dask.distributed")
    kw = dict(uncertainty=["m_p=10%", "k1=20%"], samples=4, seed=5, chunk_size=2, progress=False)
    local = robustness(**kw).to_dataset()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = robustness(scheduler=cluster.scheduler_address, **kw)
    assert remote.stats.backend == "dask"
    for name in ("phase_margin_deg", "crossover_hz", "gain_margin_db", "modulus_margin", "mimo_stable", "m_p"):
        np.testing.assert_array_equal(local[name].values, remote.to_dataset()[name].values)


@pytest.mark.slow  # two 10 kHz traverses
def test_simulated_traverse_gives_eps_m_per_sample():
    res = robustness(uncertainty=["m_p=5%"], samples=2, seed=1, simulate_velocity=0.1, progress=False)
    eps = res.to_dataset()["eps_m_rms_um"].values
    assert np.all(np.isfinite(eps)) and np.all((eps > 1.0) & (eps < 100.0))
    assert res.summary()["eps_m_rms_um"]["max"] == pytest.approx(eps.max())
