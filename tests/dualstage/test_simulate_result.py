"""The simulation's result object, the packed kernel inputs and the one stage loader."""

import dataclasses

import matplotlib
import numpy as np
import pytest

from stagelab.config import load_stage
from stagelab.dualstage import DualStage, load
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.disturbances import DisturbanceSet
from stagelab.dualstage.sim.pack import (
    MODE_C,
    MODE_F,
    OUT_NAMES,
    X_NUT,
    ControllerArrays,
    LoopConstants,
    pack,
)
from stagelab.dualstage.sim.result import SimulationResult, summary
from stagelab.dualstage.sim.settings import MODE_240HZ_ASSUMED, SimSettings
from stagelab.dualstage.sim.simulate import simulate
from stagelab.errors import StageConfigError

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def run(stage):
    return simulate(stage, tr.static(0.02), disturbances=False, seed=4)


def test_load_takes_a_name_a_file_a_document_or_a_stage(stage, tmp_path):
    assert isinstance(stage, DualStage) and stage.name == "pechgraber2025"
    assert load(stage) is stage
    doc = load_stage("pechgraber2025")
    assert load(doc) == stage
    path = tmp_path / "s.toml"
    path.write_text(doc.source.read_text())
    assert load(path).B == stage.B
    stiff = load("pechgraber2025", ["flexure.k1=50 kN/m"])
    assert stiff.k1 == pytest.approx(5e4)
    with pytest.raises(StageConfigError, match="overrides apply to a stage name or file"):
        load(stage, ["flexure.k1=50 kN/m"])


def test_result_is_frozen_and_converts_to_a_dataset(run):
    assert isinstance(run, SimulationResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.attrs = {}
    with pytest.raises(TypeError):
        run.data["y1"] = np.zeros(3)
    ds = run.to_dataset()
    assert ds.sizes["t"] == run.t.size == 201
    assert tuple(ds.data_vars) == run.names
    assert list(run.names[:len(OUT_NAMES)]) == list(OUT_NAMES)
    for name in run.names:
        assert np.array_equal(ds[name].values, run[name])
    assert ds.y1.attrs["units"] == "m" and ds.t.attrs["units"] == "s"
    assert ds.attrs["seed"] == 4 and ds.attrs["trajectory"] == "static"
    assert summary(ds) == summary(run) == run.summary()


def test_result_repr_is_one_short_line(run):
    text = repr(run)
    assert text.startswith("<SimulationResult static, dual mode, stage pechgraber2025: 201 samples")
    assert "\n" not in text and len(text) < 160


def test_result_plot_delegates_to_the_figures(run):
    fig = run.plot()
    assert len(fig.axes) == 1
    again = run.plot(ax=fig.axes[0])  # draws into the given axes
    assert again is fig and len(fig.axes[0].lines) == 2


def test_pack_names_every_kernel_input(stage):
    ctl = control_setup(stage)
    traj = tr.static(0.01, position=0.1)
    settings = SimSettings(force_limit=2.5, saturation="clip")
    inputs = pack(stage, traj, ctl, DisturbanceSet((), label="none"), settings, mode="dual", seed=0, n_sub=3)
    assert isinstance(inputs.const, LoopConstants) and isinstance(inputs.controller, ControllerArrays)
    c = inputs.const
    assert c.f_max == 2.5 and c.clip and c.n_sub == 3 and c.fs == settings.fs and c.feedback
    assert c.nonlinear and c.friction and not c.spindle_mode and c.n_modes == 1
    assert inputs.n == traj.n
    assert inputs.x[X_NUT] == pytest.approx(0.5 * (traj.q_ref[0, 0] + traj.q_ref[0, 1]))
    assert inputs.plant.modes[0, MODE_F] == MODE_240HZ_ASSUMED.f_hz
    assert tuple(inputs.plant.modes[0, MODE_C:MODE_C + 3]) == MODE_240HZ_ASSUMED.c
    assert inputs.controller.sos is ctl.sos
    assert not np.any(inputs.plant.K)  # the nonlinear plant carries no linear matrices
