"""Robustness of a fixed controller over drawn plants: seeded draws, validation, summary, dataset, figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stagelab.config import load_stage
from stagelab.dualstage import load
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.loops import analyze_loops
from stagelab.dualstage.control.spec import stage_controller
from stagelab.dualstage.robustness import (MARGINS, Uncertainty, draw_plants, parse_uncertainty, robustness,
                                           summarize)
from stagelab.errors import StageConfigError
from stagelab.sweep import read_netcdf, write_netcdf


@pytest.fixture(scope="module")
def small():
    return robustness(uncertainty=["m_p=10%", "k1=20%"], samples=3, seed=7, chunk_size=2, progress=False)


def test_same_seed_draws_the_same_plants_and_another_seed_others():
    st = load()
    u = (Uncertainty("m_p", 0.1), Uncertainty("k1", 0.2))
    a, b, c = (draw_plants(st, u, 50, s) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.values["m_p"], b.values["m_p"])
    assert not np.array_equal(a.values["m_p"], c.values["m_p"])
    assert np.all(np.abs(a.values["m_p"] / st.m_p - 1.0) <= 0.1)
    assert np.all(np.abs(a.values["k1"] / st.k1 - 1.0) <= 0.2)


def test_normal_draws_are_truncated_at_three_sigma():
    st = load()
    d = draw_plants(st, (Uncertainty("m_p", 0.1),), 4000, 0, "normal")
    dev = d.values["m_p"] / st.m_p - 1.0
    assert np.max(np.abs(dev)) <= 0.3 + 1e-12
    assert np.std(dev) == pytest.approx(0.1, rel=0.08)


@pytest.mark.parametrize("kwargs, words", [
    ({"uncertainty": ["mass=10%"], "samples": 2}, ["unknown parameter 'mass'", "m_p"]),
    ({"uncertainty": ["m_p=0"], "samples": 2}, ["> 0"]),
    ({"uncertainty": ["m_p=100%"], "samples": 2}, ["below 1"]),
    ({"uncertainty": ["m_p=40%"], "samples": 2, "distribution": "normal"}, ["below 0.3333"]),
    ({"uncertainty": ["m_p=10%"], "samples": 0}, ["at least 1 sample"]),
    ({"uncertainty": ["m_p=10%"], "samples": 2, "distribution": "lognormal"}, ["uniform or normal"]),
    ({"uncertainty": ["m_p=10%", "m_p=5%"], "samples": 2}, ["given twice"]),
    ({"uncertainty": [], "samples": 2}, ["at least one"]),
    ({"uncertainty": ["m_p=10%"], "samples": 2, "scheduler": "http://x:1"}, ["unknown scheme"]),
    ({"uncertainty": ["m_p=10%"], "samples": 2, "simulate_velocity": -0.1}, ["positive traverse velocity"]),
    ({"uncertainty": ["x_g=10%"], "samples": 2, "stage": load_stage("pechgraber2025", ["platform.x_g=0"])},
     ["nominal value 0"]),
])
def test_inputs_are_checked_before_any_work(kwargs, words):
    with pytest.raises(StageConfigError) as exc:
        robustness(progress=False, **kwargs)
    for w in words:
        assert w in str(exc.value)


def test_uncertainty_spec_parses_percent_and_fraction():
    assert parse_uncertainty("m_p=10%") == Uncertainty("m_p", 0.1)
    assert parse_uncertainty(" k1 = 0.2 ") == Uncertainty("k1", 0.2)
    with pytest.raises(StageConfigError, match="KEY=REL"):
        parse_uncertainty("m_p")


def test_dataset_holds_margins_over_sample_regime_channel(small):
    ds = small.to_dataset()
    assert dict(ds.sizes) == {"sample": 3, "regime": 2, "channel": 3}
    for m in MARGINS:
        assert ds[m].dims == ("sample", "regime", "channel")
    assert ds["stable"].dims == ("sample",)
    np.testing.assert_array_equal(ds["m_p"].values, draw_plants(load(), (Uncertainty("m_p", 0.1),
                                                                         Uncertainty("k1", 0.2)), 3, 7).values["m_p"])


def test_a_sample_equals_the_fixed_loop_table_of_its_plant(small):
    ds = small.to_dataset()
    st = load()
    plant = st.replace(m_p=float(ds["m_p"][1]), k1=float(ds["k1"][1]))
    table = analyze_loops(build_control(plant, stage_controller(st)), n=4000).to_json()
    for reg in ("stiction", "sliding"):
        for ch in ("yaw", "pitch", "translation"):
            for m in MARGINS:
                assert float(ds[m].sel(sample=1, regime=reg, channel=ch)) == pytest.approx(table[reg][ch][m], rel=1e-9)


def test_summary_has_the_documented_layout(small):
    s = small.summary()
    assert s["samples"] == 3 and 0.0 <= s["stable_fraction"] <= 1.0
    assert set(s["margins"]) == {"stiction", "sliding"}
    for chans in s["margins"].values():
        assert set(chans) == {"yaw", "pitch", "translation"}
        for m in chans.values():
            for key in ("phase_margin_deg", "crossover_hz", "gain_margin_db"):
                assert set(m[key]) == {"min", "p05", "median"}
                assert m[key]["min"] <= m[key]["p05"] <= m[key]["median"]
    assert s["eps_m_rms_um"] is None
    json.dumps(s)


def test_nominal_stage_without_spread_reproduces_the_nominal_loop_table(table1_loops):
    res = robustness(uncertainty=["m_p=1e-12"], samples=1, progress=False, n=20000)
    table = table1_loops().to_json()
    ds = res.to_dataset()
    for m in MARGINS:
        assert float(ds[m].sel(sample=0, regime="stiction", channel="yaw")) == pytest.approx(
            table["stiction"]["yaw"][m], rel=1e-9)


def test_repr_plot_and_netcdf_round_trip(small, tmp_path):
    r = repr(small)
    assert "3 samples" in r and "m_p" in r and "stable" in r
    fig = small.plot()
    assert len(fig.axes) >= 6
    path = write_netcdf(small.to_dataset(), tmp_path / "r.nc")
    back = read_netcdf(path)
    np.testing.assert_array_equal(back["phase_margin_deg"].values, small.to_dataset()["phase_margin_deg"].values)
    assert summarize(back)["margins"] == summarize(small.to_dataset())["margins"]
