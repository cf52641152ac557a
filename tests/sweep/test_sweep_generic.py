"""The generic sweep machinery on a synthetic, analytic evaluation function."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from stagelab.errors import StageConfigError
from stagelab.sweep import (
    SCHEDULER_ENV,
    Grid,
    Parameter,
    RandomDesign,
    SweepError,
    SyntheticEvaluator,
    parse_grid_spec,
    parse_random_spec,
    read_netcdf,
    run_sweep,
    scheduler_address,
)

PARAMS = {
    "x": Parameter("x", "1", minimum=-10, maximum=10),
    "y": Parameter("y", "m"),
    "k": Parameter("k", choices=("a", "b", "c")),
}


def _grid(*specs: str) -> Grid:
    return Grid(tuple(parse_grid_spec(s, PARAMS) for s in specs))


def test_list_and_inclusive_range():
    assert parse_grid_spec("x=0,0.2,0.4", PARAMS).values == (0.0, 0.2, 0.4)
    assert parse_grid_spec("x=0:1:0.2", PARAMS).values == (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
    assert parse_grid_spec("x=0:100%:20%", PARAMS).values == (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
    assert parse_grid_spec("x=1:0:-0.5", PARAMS).values == (1.0, 0.5, 0.0)


def test_units_in_spec():
    axis = parse_grid_spec("y=0:20um:5um", PARAMS)
    np.testing.assert_allclose(axis.values, [0, 5e-6, 10e-6, 15e-6, 20e-6])
    assert axis.unit == "m"


def test_categorical_spec():
    assert parse_grid_spec("k=a,c", PARAMS).values == ("a", "c")


@pytest.mark.parametrize(
    "spec, words",
    [
        ("x=abc", ["x=abc", "abc"]),
        ("x=1:0:0.2", ["x=1:0:0.2", "empty range"]),
        ("z=1,2", ["'z'", "unknown sweep parameter", "x, y"]),
        ("x=", ["'x='", "no values"]),
        ("x=0:1", ["x=0:1", "start:stop:step"]),
        ("x=0:1:0", ["x=0:1:0", "non-zero"]),
        ("x=0,0", ["x=0,0", "repeats"]),
        ("x=0,,1", ["x=0,,1", "empty value"]),
        ("x=11", ["x=11", "maximum"]),
        ("y=3 kg", ["y=3 kg", "dimension"]),
        ("k=d", ["k=d", "not a choice"]),
        ("cm0.2", ["cm0.2", "NAME=VALUES"]),
    ],
)
def test_bad_grid_spec_names_it(spec, words):
    with pytest.raises(StageConfigError) as info:
        parse_grid_spec(spec, PARAMS)
    for w in words:
        assert w in str(info.value)


def test_grid_result_is_the_function_cell_by_cell():
    grid = _grid("x=0:1:0.25", "y=0,1,2", "k=a,b")
    ds = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=7, progress=False).to_dataset()
    assert ds.f.dims == ("x", "y", "k")
    for x in ds.x.values:
        for y in ds.y.values:
            expected = x + 2 * y**2
            assert ds.f.sel(x=x, y=y).values.tolist() == [expected, expected]


def test_chunking_does_not_change_results():
    grid = _grid("x=0:1:0.1", "y=0:2:0.5")
    a = run_sweep(SyntheticEvaluator(), grid, ["f"], chunk_size=1, progress=False).to_dataset()
    b = run_sweep(SyntheticEvaluator(), grid, ["f"], chunk_size=1000, progress=False).to_dataset()
    np.testing.assert_array_equal(a.f.values, b.f.values)


def test_netcdf_round_trip(tmp_path):
    out = tmp_path / "s.nc"
    grid = _grid("x=0:1:0.5", "y=0:2um:1um", "k=a,b,c")
    ds = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], out=out, progress=False,
                   attrs={"stage": "synthetic", "flag": True, "extra": {"a": 1}},
                   metric_attrs={"f": {"units": "1"}}).to_dataset()
    back = read_netcdf(out)
    xr.testing.assert_identical(back, ds)
    assert back.attrs["stage"] == "synthetic"
    assert back.y.attrs["units"] == "m"
    assert not (tmp_path / "s.nc.parts").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["s.nc"]  # no temporary files left


def test_interrupted_sweep_resumes_to_the_same_file(tmp_path):
    grid = _grid("x=0:1:0.1", "y=0:1:0.25")  # 55 points
    ref_path = tmp_path / "ref.nc"
    ref = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=5, out=ref_path, progress=False).to_dataset()

    out = tmp_path / "run.nc"
    with pytest.raises(RuntimeError, match="synthetic failure"):
        run_sweep(SyntheticEvaluator(fail_after=4), grid, ["f", "g"], chunk_size=5, out=out, progress=False)
    assert not out.exists()
    parts = sorted(p.name for p in (tmp_path / "run.nc.parts").glob("chunk_*.npz"))
    assert len(parts) == 4

    res = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=5, out=out, resume=True, progress=False)
    ds, stats = res.dataset, res.stats
    assert stats.loaded_chunks == 4 and stats.computed_chunks == stats.n_chunks - 4
    xr.testing.assert_identical(read_netcdf(out), read_netcdf(ref_path))
    xr.testing.assert_identical(ds, ref)

    # resuming a finished sweep computes nothing
    stats = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=5, out=out, resume=True, progress=False).stats
    assert stats.computed_chunks == 0


_KILLED_SWEEP = """
import sys
from stagelab.sweep import Grid, Parameter, SyntheticEvaluator, parse_grid_spec, run_sweep
P = {"x": Parameter("x", "1"), "y": Parameter("y", "m")}
grid = Grid((parse_grid_spec("x=0:1:0.1", P), parse_grid_spec("y=0:1:0.25", P)))
run_sweep(SyntheticEvaluator(delay=0.2), grid, ["f", "g"], chunk_size=5, out=sys.argv[1], progress=False)
"""


def test_sweep_killed_with_sigkill_resumes_to_the_same_file(tmp_path):
    """A real interruption: the sweep runs in a subprocess that is SIGKILLed after some chunks."""
    grid = _grid("x=0:1:0.1", "y=0:1:0.25")  # 55 points, 11 chunks of 5
    ref = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=5, out=tmp_path / "ref.nc", progress=False).to_dataset()
    out = tmp_path / "run.nc"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_SWEEP, str(out)])
    parts = tmp_path / "run.nc.parts"
    try:
        deadline = time.monotonic() + 60
        while len(list(parts.glob("chunk_*.npz"))) < 3:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    done = len(list(parts.glob("chunk_*.npz")))
    assert 3 <= done < 11
    assert not out.exists()  # nothing under the output name until the sweep is complete
    res = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=5, out=out, resume=True, progress=False)
    ds, stats = res.dataset, res.stats
    assert stats.loaded_chunks == done and stats.computed_chunks == 11 - done
    xr.testing.assert_identical(read_netcdf(out), read_netcdf(tmp_path / "ref.nc"))
    xr.testing.assert_identical(ds, ref)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.nc", "run.nc"]  # sidecar removed, no temporary files


def test_resume_refuses_chunks_of_another_sweep(tmp_path):
    out = tmp_path / "run.nc"
    grid = _grid("x=0:1:0.1")
    with pytest.raises(RuntimeError):
        run_sweep(SyntheticEvaluator(fail_after=1), grid, ["f"], chunk_size=2, out=out, progress=False)
    with pytest.raises(SweepError, match="different sweep"):
        run_sweep(SyntheticEvaluator(a=3.0), grid, ["f"], chunk_size=2, out=out, resume=True, progress=False)


def test_resume_refuses_a_finished_file_of_another_sweep_and_leaves_it_untouched(tmp_path):
    out = tmp_path / "run.nc"
    grid = _grid("x=0:1:0.1", "y=0:1:0.1")  # 121 points
    run_sweep(SyntheticEvaluator(), grid, ["f", "g"], out=out, progress=False)
    before = out.read_bytes()
    cases = [
        (SyntheticEvaluator(), _grid("x=0,1"), ["f", "g"], None,
         r"plan: stored 121-point grid over x \(11\), y \(11\), requested 2-point grid over x \(2\); chunk size: stored 8"),
        (SyntheticEvaluator(), _grid("x=0:1:0.1", "y=0:2:0.2"), ["f", "g"], None, r"plan: the values of x \(11\), y \(11\) differ"),
        (SyntheticEvaluator(a=3.0), grid, ["f", "g"], None, r"evaluation: the evaluation function differs"),
        (SyntheticEvaluator(), grid, ["f"], None, r"metrics: stored f, g, requested f"),
        (SyntheticEvaluator(), grid, ["f", "g"], 5, r"chunk size: stored 8, requested 5"),
    ]
    for evaluate, plan, metrics, chunk, expected in cases:
        with pytest.raises(SweepError, match=r"^--resume: .*run.nc holds a different sweep \(" + expected):
            run_sweep(evaluate, plan, metrics, chunk_size=chunk, out=out, resume=True, progress=False)
        assert out.read_bytes() == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    assert run_sweep(SyntheticEvaluator(), grid, ["f", "g"], out=out, resume=True, progress=False).stats.computed_chunks == 0
    assert out.read_bytes() == before


def test_resume_refuses_a_file_that_is_not_a_sweep(tmp_path):
    out = tmp_path / "notes.nc"
    out.write_text("my notes\n")
    with pytest.raises(SweepError, match=r"notes.nc is not a stagelab sweep file .* left unchanged"):
        run_sweep(SyntheticEvaluator(), _grid("x=0,1"), ["f"], out=out, resume=True, progress=False)
    assert out.read_text() == "my notes\n"


def test_resume_message_says_what_differs_in_a_sidecar(tmp_path):
    out = tmp_path / "run.nc"
    with pytest.raises(RuntimeError):
        run_sweep(SyntheticEvaluator(fail_after=1), _grid("x=0:1:0.1"), ["f"], chunk_size=2, out=out, progress=False)
    with pytest.raises(SweepError, match=r"chunks of a different sweep \(metrics: stored f, requested g\)"):
        run_sweep(SyntheticEvaluator(), _grid("x=0:1:0.1"), ["g"], chunk_size=2, out=out, resume=True, progress=False)


def test_random_design_is_seeded_and_chunk_independent():
    ranges = tuple(parse_random_spec(s, PARAMS) for s in ("x=0:1", "y=0,1,2", "k=a,b"))
    a = run_sweep(SyntheticEvaluator(), RandomDesign(ranges, 200, seed=7), ["f"], chunk_size=13, progress=False).to_dataset()
    b = run_sweep(SyntheticEvaluator(), RandomDesign(ranges, 200, seed=7), ["f"], chunk_size=200, progress=False).to_dataset()
    c = run_sweep(SyntheticEvaluator(), RandomDesign(ranges, 200, seed=8), ["f"], progress=False).to_dataset()
    xr.testing.assert_equal(a.f, b.f)
    assert not np.array_equal(a.f.values, c.f.values)
    assert a.f.dims == ("design",)
    assert set(np.unique(a.y.values)) <= {0.0, 1.0, 2.0}
    np.testing.assert_allclose(a.f.values, a.x.values + 2 * a.y.values**2)


def test_metric_missing_from_evaluation_is_an_error():
    with pytest.raises(SweepError, match="no metric 'h'"):
        run_sweep(SyntheticEvaluator(), _grid("x=0,1"), ["h"], progress=False)


def test_dask_local_cluster_equals_in_process(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    grid = _grid("x=0:1:0.25", "y=0,1,2", "k=a,b")
    local = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=4, progress=False).to_dataset()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = run_sweep(SyntheticEvaluator(), grid, ["f", "g"], chunk_size=4, progress=False,
                           scheduler=cluster.scheduler_address, out=tmp_path / "d.nc").to_dataset()
    xr.testing.assert_identical(local.drop_attrs(), remote.drop_attrs())
    np.testing.assert_array_equal(local.f.values, read_netcdf(tmp_path / "d.nc").f.values)


def test_scheduler_address_from_option_or_environment(monkeypatch):
    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    assert scheduler_address(None) is None
    monkeypatch.setenv(SCHEDULER_ENV, "tcp://10.0.0.1:8786")
    assert scheduler_address(None) == "tcp://10.0.0.1:8786"
    assert scheduler_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"


@pytest.mark.slow  # the client retries for its 20 s connect timeout
def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(SweepError, match="cannot connect to the Dask scheduler"):
        run_sweep(SyntheticEvaluator(), _grid("x=0,1"), ["f"], progress=False, scheduler="tcp://127.0.0.1:9")


@pytest.mark.parametrize("address, words", [
    ("http://127.0.0.1:8786", ["'http'", "unknown scheme", "tcp://HOST:PORT"]),
    ("tcp://127.0.0.1", ["needs a host and a port"]),
    ("tcp://:8786", ["needs a host and a port"]),
    ("tcp://host:port", ["needs a host and a port"]),
])
def test_malformed_scheduler_address_is_an_error_before_any_work(tmp_path, address, words):
    out = tmp_path / "s.nc"
    with pytest.raises(StageConfigError) as info:
        run_sweep(SyntheticEvaluator(), _grid("x=0,1"), ["f"], progress=False, scheduler=address, out=out)
    for w in words:
        assert w in str(info.value)
    assert list(tmp_path.iterdir()) == []  # no sidecar, no output


def test_sweep_result_has_a_dataset_stats_a_plot_and_a_short_repr():
    res = run_sweep(SyntheticEvaluator(), _grid("x=0:1:0.5", "y=0,1"), ["f", "g"], chunk_size=2, progress=False)
    assert repr(res) == "SweepResult(x=3, y=2: f, g; 3 chunks computed, 0 reused, in-process)"
    assert res.to_dataset() is res.dataset and res.metrics == ("f", "g")
    assert res.stats.n_points == 6 and res.stats.computed_chunks == 3
    fig = res.plot("g")
    assert fig.axes and fig.axes[0].lines
