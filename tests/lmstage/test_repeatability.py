"""Repeatability Monte Carlo of [Cho2022] Figs. 27-28."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.lmstage.design import DesignSpace, stage_with_design
from stagelab.lmstage import load
from stagelab.lmstage.repeatability import RepeatabilitySpec, run_repeatability


@pytest.fixture(scope="module")
def balanced():
    """The x stage with a balancing weight that puts the CM on the drive line (80 %)."""
    st = load("cho2022-xstage")
    return stage_with_design(st, DesignSpace(budget=80.0, region_y=(0.4475, 0.4475)), 70.0, 0.4475)


def test_same_seed_same_numbers():
    st = load("cho2022-xstage")
    spec = RepeatabilitySpec(cycles=5)
    a = run_repeatability(st, spec, seed=11)
    b = run_repeatability(st, spec, seed=11)
    c = run_repeatability(st, spec, seed=12)
    np.testing.assert_array_equal(a.err_x_um, b.err_x_um)
    np.testing.assert_array_equal(a.err_y_um, b.err_y_um)
    assert a.sigma_x_um == b.sigma_x_um
    assert not np.array_equal(a.err_x_um, c.err_x_um)


def test_sigma_shrinks_with_the_balancing_weight(balanced):
    assert balanced.cm == pytest.approx(0.8, abs=1e-3)
    spec = RepeatabilitySpec(cycles=10)
    without = run_repeatability(balanced, spec, seed=5, balancing=False)
    with_ = run_repeatability(balanced, spec, seed=5, balancing=True)
    assert with_.sigma_x_um < 0.8 * without.sigma_x_um
    assert with_.sigma_level_x > without.sigma_level_x
    assert with_.range_x_um < without.range_x_um


def test_shapes_and_sigma_level_definition():
    st = load("cho2022-xstage")
    r = run_repeatability(st, RepeatabilitySpec(cycles=4, points=6, columns=3), seed=0)
    assert r.err_x_um.shape == (6, 4)
    np.testing.assert_allclose(r.dev_x_um.mean(axis=1), 0, atol=1e-12)
    assert r.sigma_level_x == pytest.approx(1.0 / r.sigma_x_um)
    assert r.range_x_um == pytest.approx(float((r.err_x_um.max(1) - r.err_x_um.min(1)).max()))
    assert repr(r).startswith("RepeatabilityResult(6 points x 4 cycles, seed 0, with balancing: sigma x ")
    ds = r.to_dataset()
    assert ds.err_x.dims == ("point", "cycle") and ds.err_x.attrs["units"] == "um"
    np.testing.assert_array_equal(ds.err_x.values, r.err_x_um)
    fig = r.plot()
    assert fig.axes and fig.axes[0].get_xlabel() == "x deviation [um]"


def test_without_random_effects_there_is_no_scatter():
    st = load("cho2022-xstage")
    spec = RepeatabilitySpec(cycles=3, points=3, mu_block_sigma=0, mu_move_sigma=0, pa_sigma=0, servo_sigma_x=0,
                             servo_sigma_y=0, hold=(1.0, 1.0))
    r = run_repeatability(st, spec, seed=0)
    assert r.sigma_x_um < 1e-9 and r.sigma_y_um < 1e-12


def test_cli_repeatability_json_and_plot(tmp_path):
    js, png = tmp_path / "r.json", tmp_path / "r.png"
    res = CliRunner().invoke(app, ["repeatability", "cho2022-xstage", "--cycles", "5", "--seed", "4", "--no-balancing",
                                   "--json", str(js), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    payload = json.loads(js.read_text())
    for key in ("sigma_x_um", "sigma_y_um", "range_x_um", "range_y_um", "sigma_level_x", "sigma_level_y", "seed"):
        assert key in payload
    assert payload["seed"] == 4 and payload["balancing"] is False
    assert "with_balancing" in payload
    assert png.stat().st_size > 1000
