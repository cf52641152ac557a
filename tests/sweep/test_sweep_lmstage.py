"""Sweeps of the yaw model: cell-by-cell equality with single runs, CLI, Dask cluster."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.errors import StageConfigError
from stagelab.lmstage import Numerics, YawModel, load, simulate
from stagelab.lmstage.simulate import kernel_threads
from stagelab.lmstage.studies import StudyEvaluator, apply_point, evaluate_stages, run_study, sweep_parameters
from stagelab.sweep import Grid, parse_grid_spec, read_netcdf, run_sweep
from stagelab.lmstage.design import DesignSpace, stage_with_design


@pytest.fixture(scope="module")
def no4():
    return load("cho2022-no4")


def test_grid_sweep_equals_single_yaw_runs_cell_by_cell(no4):
    ds = run_study(no4, ["cm=0,0.8", "cs=0:1:0.5"], fixed={"fo": 0.8}, progress=False).to_dataset()
    assert ds.yaw_urad.dims == ("cm", "cs")
    for cm in (0.0, 0.8):
        for cs in (0.0, 0.5, 1.0):
            st = no4.with_study(fo=0.8, cm=cm, cs=cs)
            cell = ds.sel(cm=cm, cs=cs)
            # same model, integrator, step and step-halving refinement as simulate() (= stagelab yaw): bit for bit
            single = simulate(st)
            assert float(cell.yaw_urad) == single.yaw * 1e6
            assert float(cell.yaw_error_um) == pytest.approx(single.yaw * 1e6 * 1.0, rel=1e-15, abs=1e-18)  # w = 1 m
            s = single.settling_time * 1e3
            assert (np.isnan(s) and np.isnan(float(cell.settling_ms))) or float(cell.settling_ms) == s


def test_sweep_cells_equal_the_stagelab_yaw_cli_where_it_refines_the_step(tmp_path):
    """Undamped No.3: `stagelab yaw` halves its default step (the yaw changes by > 1e-4 relative);
    without the same refinement the sweep differed by ~1e-4 relative. Compared through the CLI JSON."""
    out = tmp_path / "s.nc"
    runner = CliRunner()
    r = runner.invoke(app, ["sweep", "cho2022-no3", "--grid", "damping=0,1e4", "--grid", "cs=0,0.6", "--fo", "0.8",
                            "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    ds = read_netcdf(out)
    refined = 0
    for damping in ds.damping.values:
        for cs in ds.cs.values:
            js = tmp_path / f"y_{damping:g}_{cs:g}.json"
            r = runner.invoke(app, ["yaw", "cho2022-no3", "--fo", "0.8", "--cs", repr(float(cs)),
                                    "--damping", repr(float(damping)), "--json", str(js)])
            assert r.exit_code == 0, r.output
            y = json.loads(js.read_text())
            st = load("cho2022-no3").with_study(fo=0.8, cs=float(cs), damping=float(damping))
            refined += y["dt_s"] < simulate(st, numerics=Numerics(check_convergence=False)).dt  # stagelab yaw halved its default step
            cell = ds.sel(damping=damping, cs=cs)
            assert float(cell.yaw_urad) == y["yaw_urad"]
            assert float(cell.yaw_error_um) == y["yaw_error_um"]
            assert np.isnan(float(cell.settling_ms)) if y["settling_ms"] is None or np.isnan(y["settling_ms"]) \
                else float(cell.settling_ms) == y["settling_ms"]
    assert refined >= 1  # the case really exercises the refinement


def test_cho2022_pa_sweep_equals_single_runs(no4):
    ds = run_study(no4, ["pa=0:10um:5um"], fixed={"fo": 0.8},
                   metrics=["yaw_urad"], progress=False, model=YawModel("cho2022", "paper")).to_dataset()
    for pa in ds.pa.values:
        single = simulate(no4.with_study(fo=0.8, pa=float(pa)), YawModel("cho2022", "paper", pa_lever_arm=1.0))
        assert float(ds.yaw_urad.sel(pa=pa)) == single.yaw * 1e6  # as stagelab yaw would with arm w


def test_chunk_policy_agrees_with_design_policy(no4):
    a = run_study(no4, ["cs=0,0.5,1"], fixed={"fo": 0.8}, metrics=["yaw_urad"], progress=False, dt_policy="design").to_dataset()
    b = run_study(no4, ["cs=0,0.5,1"], fixed={"fo": 0.8}, metrics=["yaw_urad"], progress=False, dt_policy="chunk",
                  chunk_size=3).to_dataset()
    np.testing.assert_allclose(a.yaw_urad.values, b.yaw_urad.values, rtol=1e-4)


def test_chunk_policy_with_stiff_friction_agrees_with_stagelab_yaw_integrator(no4):
    """High friction with a large PA is the stiffest case of the chunk step (guides' modes only)."""
    stages = [apply_point(no4, {"fo": 0.7, "cm": 0.6, "cs": cs, "mu": 0.2, "pa": 20e-6}) for cs in (0.0, 0.5, 0.9)]
    fast = evaluate_stages(stages, dt_policy="chunk")
    ref = evaluate_stages(stages, dt_policy="design")
    np.testing.assert_allclose(fast["yaw_urad"], ref["yaw_urad"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast["settling_ms"], ref["settling_ms"], rtol=0, atol=0.5)
    cho_fast = evaluate_stages(stages, dt_policy="chunk", model="cho2022")
    cho_ref = evaluate_stages(stages, dt_policy="design", model="cho2022")
    np.testing.assert_allclose(cho_fast["yaw_urad"], cho_ref["yaw_urad"], rtol=0, atol=1e-3)


def test_sweep_parameters_and_mapping(no4):
    params = sweep_parameters(no4)
    for name in ("fo", "cm", "cs", "pa", "mu", "damping", "width", "aspect", "rail1_guide", "rail2_guide", "t_acc"):
        assert name in params
    wide = apply_point(no4, {"width": 0.5, "fo": 0.8})
    assert wide.platform.width == 0.5 and wide.platform.mass == pytest.approx(97.5 / 2)
    assert wide.drive.offset == pytest.approx(0.2)
    assert {b.y for b in wide.blocks} == {0.25, -0.25}
    ss = apply_point(no4, {"rail2_guide": "simply_supported"})
    assert all(b.stiffness == 0 for b in ss.blocks if b.rail == "rail 2")
    assert apply_point(no4, {"aspect": 1.0}).platform.width == pytest.approx(0.5)
    with pytest.raises(StageConfigError, match="unknown sweep parameter"):
        apply_point(no4, {"zz": 1.0})


def test_point_mass_sweep_moves_an_explicit_cm_like_the_design():
    x = load("cho2022-xstage")
    swept = apply_point(x, {"pm1_mass": 30.0, "pm1_y": 0.4475})
    designed = stage_with_design(x, DesignSpace(budget=30.0, region_y=(0.4475, 0.4475)), 30.0, 0.4475)
    assert swept.platform.centre_of_mass == pytest.approx(designed.platform.centre_of_mass, abs=1e-12)
    assert swept.cm > x.cm


def test_width_sweep_matches_bundled_platform(no4):
    """Width 0.5 m at constant areal density is Table 2's No.2 platform."""
    no2 = load("cho2022-no2")
    ds = run_study(no4, ["width=0.5"], fixed={"fo": 0.8}, metrics=["yaw_urad"], progress=False).to_dataset()
    single = simulate(no2.with_study(fo=0.8), numerics=Numerics(check_convergence=False))
    # Table 2 gives 48.8 kg, constant areal density 48.75 kg: 0.1 % apart
    assert float(ds.yaw_urad.sel(width=0.5)) == pytest.approx(single.yaw * 1e6, rel=2e-3)


def test_cli_sweep_writes_netcdf_json_plot(tmp_path):
    out, js, png = tmp_path / "s.nc", tmp_path / "s.json", tmp_path / "s.png"
    r = CliRunner().invoke(app, ["sweep", "cho2022-no4", "--grid", "cm=0,0.8", "--grid", "cs=0:1:0.5", "--fo", "0.8",
                                 "--out", str(out), "--json", str(js), "--plot", str(png), "--no-progress"])
    assert r.exit_code == 0, r.output
    ds = read_netcdf(out)
    assert set(ds.data_vars) == {"yaw_urad", "settling_ms", "yaw_error_um", "travel_fraction"}
    for key in ("stage", "formulation", "numerics", "stagelab_version"):
        assert key in ds.attrs
    payload = json.loads(js.read_text())
    assert payload["dims"] == ["cm", "cs"] and payload["shape"] == [2, 3]
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("spec, word", [("cm=abc", "cm=abc"), ("cs=1:0:0.2", "empty range"), ("zz=1", "'zz'")])
def test_cli_bad_grid_spec_names_it(tmp_path, spec, word):
    r = CliRunner().invoke(app, ["sweep", "cho2022-no4", "--grid", spec, "--out", str(tmp_path / "x.nc")])
    assert r.exit_code == 2
    assert word in r.output.replace("\n", " ")
    assert not (tmp_path / "x.nc").exists()


def test_random_sweep_is_seeded(no4):
    a = run_study(no4, ["cm=0:1", "cs=0:1"], fixed={"fo": 0.8}, random=6, seed=3, metrics=["yaw_urad"], progress=False).to_dataset()
    b = run_study(no4, ["cm=0:1", "cs=0:1"], fixed={"fo": 0.8}, random=6, seed=3, metrics=["yaw_urad"], progress=False).to_dataset()
    xr.testing.assert_identical(a, b)
    assert a.yaw_urad.dims == ("design",)


def test_yaw_model_sweep_on_local_cluster_equals_in_process(no4, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    ev = StudyEvaluator(no4, fixed=(("fo", 0.8),))
    grid = Grid((parse_grid_spec("cm=0,0.8", sweep_parameters(no4)), parse_grid_spec("cs=0,1", sweep_parameters(no4))))
    local = run_sweep(ev, grid, ["yaw_urad", "settling_ms"], chunk_size=2, progress=False).to_dataset()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = run_sweep(ev, grid, ["yaw_urad", "settling_ms"], chunk_size=2, progress=False,
                           scheduler=cluster.scheduler_address).to_dataset()
        with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
            in_task = client.submit(kernel_threads, pure=False).result()
    xr.testing.assert_identical(local, remote)
    assert in_task == 1 or "NUMBA_NUM_THREADS" in os.environ  # the worker's threads are a sweep's parallelism


def test_cli_resume_of_another_sweep_is_one_line_and_leaves_the_file(tmp_path):
    out = tmp_path / "r.nc"
    base = ["sweep", "cho2022-no4", "--out", str(out), "--no-progress", "--chunk-size", "2"]
    runner = CliRunner()
    first = runner.invoke(app, base + ["--no-refine", "--grid", "cm=0,0.4,0.8"])
    assert first.exit_code == 0, first.output
    before = out.read_bytes()
    for extra, expected in [
        (["--grid", "cm=0,0.8"], "plan: stored 3-point grid over cm (3), requested 2-point grid over cm (2)"),
        (["--grid", "cm=0,0.4,0.8", "--set", "friction.mu=0.03"], "evaluation: stage differs"),
        (["--grid", "cm=0,0.4,0.8", "--fo", "0.5"], "evaluation: fixed differs"),
        (["--grid", "cm=0,0.4,0.8", "--metric", "peak_urad"], "metrics: stored yaw_urad"),
    ]:
        res = runner.invoke(app, base + extra + ["--no-refine", "--resume"])
        assert res.exit_code == 2, res.output
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: --resume: ") and "holds a different sweep" in lines[0], res.output
        assert expected in lines[0] and "is left unchanged" in lines[0], res.output
        assert out.read_bytes() == before
    res = runner.invoke(app, base + ["--no-refine", "--grid", "cm=0,0.8", "--seed", "5"])
    assert res.exit_code == 2 and res.output.strip() == "error: --seed: 5 has no effect without --random (it seeds the random designs)"
    assert out.read_bytes() == before
    res = runner.invoke(app, [*base, "--grid", "cm=0,0.8", "--refine", "--numerics", "cho2022"])
    assert res.exit_code == 2 and res.output.strip().startswith("error: --refine: the step-halving check is part of")
    assert out.read_bytes() == before


def test_cli_resume_computes_nothing_twice(tmp_path):
    out = tmp_path / "r.nc"
    args = ["sweep", "cho2022-no4", "--grid", "cm=0,0.4,0.8", "--fo", "0.8", "--out", str(out), "--no-progress",
            "--chunk-size", "1"]
    runner = CliRunner()
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    again = runner.invoke(app, args + ["--resume"])
    assert again.exit_code == 0, again.output
    assert "0 computed, 3 reused" in again.output.replace("\n", " ")
