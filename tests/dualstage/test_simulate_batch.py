"""Batched dual-stage runs (stagelab.dualstage.simulate_batch) against single simulate calls."""

import subprocess
import sys

import numpy as np
import pytest

from stagelab.dualstage import load, simulate_batch
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import simulate
from stagelab.errors import SimulationError, StageConfigError

HOLD = tr.static(0.02)


@pytest.fixture(scope="module")
def stage():
    return load("pechgraber2025")


@pytest.fixture(scope="module")
def ctl(stage):
    return control_setup(stage)


def _assert_identical(single, run):
    assert single.names == run.names
    for name in (*single.names, "t"):
        np.testing.assert_array_equal(run[name], single[name], err_msg=name)


def test_batch_of_seeds_equals_single_runs_bit_for_bit(stage, ctl):
    batch = simulate_batch(stage, HOLD, seeds=[0, 3, 7], control=ctl)
    assert len(batch) == 3 and batch.ok.all()
    for r, seed in enumerate((0, 3, 7)):
        _assert_identical(simulate(stage, HOLD, seed=seed, control=ctl), batch[r])
        assert batch[r].attrs["seed"] == seed
    assert not np.array_equal(batch[0]["y1_meas"], batch[1]["y1_meas"])


def test_runs_of_different_length_share_the_longest_time_axis(stage, ctl):
    trajs = [tr.static(0.01), tr.static(0.03)]
    batch = simulate_batch(stage, trajs, control=ctl, settings=SimSettings(chunk=70))
    for r, traj in enumerate(trajs):
        _assert_identical(simulate(stage, traj, control=ctl, settings=SimSettings(chunk=70)), batch[r])
    ds = batch.to_dataset()
    assert dict(ds.sizes) == {"run": 2, "t": trajs[1].n}
    assert np.isnan(ds["y1"].values[0, trajs[0].n:]).all()
    np.testing.assert_array_equal(ds["y1"].values[1], batch[1]["y1"])
    assert list(ds["steps"].values) == [trajs[0].n, trajs[1].n]


def test_perturbed_plants_under_one_fixed_controller(stage, ctl):
    plants = [stage, stage.replace(m_p=stage.m_p * 1.05), stage.replace(k1=stage.k1 * 0.9)]
    batch = simulate_batch(plants, HOLD, control=ctl, seeds=1)
    for r, plant in enumerate(plants):
        _assert_identical(simulate(plant, HOLD, control=ctl, seed=1), batch[r])


def test_stopped_run_is_marked_or_raised_naming_the_run(stage, ctl):
    weak = stage.replace(F_max=1e-3)
    batch = simulate_batch([stage, weak], HOLD, control=ctl, errors="mark")
    assert list(batch.status) == [0, 1]
    assert batch.messages[1].startswith("run 1: actuator saturation")
    assert 0 < batch[1].t.size < HOLD.n and batch[0].t.size == HOLD.n
    assert [s["status"] for s in batch.summary()] == [0, 1]
    with pytest.raises(SimulationError, match="run 1: actuator saturation"):
        simulate_batch([stage, weak], HOLD, control=ctl)


def test_per_run_sequences_of_different_lengths_are_rejected(stage, ctl):
    with pytest.raises(StageConfigError) as exc:
        simulate_batch(stage, [HOLD, HOLD], seeds=[0, 1, 2], control=ctl)
    assert exc.value.key == "runs"
    with pytest.raises(StageConfigError) as exc:
        simulate_batch(stage, HOLD, control=ctl, errors="ignore")
    assert exc.value.key == "errors"


@pytest.mark.slow
def test_dask_local_cluster_equals_in_process(stage, ctl):
    distributed = pytest.importorskip("dask.distributed")
    local = simulate_batch(stage, HOLD, seeds=[0, 1, 2], control=ctl)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster, \
            distributed.Client(cluster) as client:
        remote = simulate_batch(stage, HOLD, seeds=[0, 1, 2], control=ctl, scheduler=client, runs_per_task=2)
    for a, b in zip(local, remote):
        _assert_identical(a, b)


def test_simulation_modules_import_no_dataset_plot_or_cluster_libraries():
    code = ("import sys, stagelab.dualstage.sim.batch, stagelab.dualstage.sim.simulate; "
            "print(*[m in sys.modules for m in ('dask', 'matplotlib', 'sympy', 'xarray')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False"] * 4
