"""Options of the yaw model (validated once), the packed kernel inputs and the result objects."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from stagelab.errors import StageConfigError
from stagelab.lmstage import Numerics, Packed, YawModel, pack, simulate, simulate_batch
from stagelab.lmstage.options import CHO2022_DAMPING_SCALE
from stagelab.lmstage.pack import CHO2022, FLAGS, NEWTON_EULER, initial_state



@pytest.mark.parametrize("make, key, words", [
    (lambda: YawModel("euler"), "formulation", "expected one of newton-euler, cho2022, got 'euler'"),
    (lambda: YawModel(pa_model="table9"), "pa_model", "expected one of physical, paper, got 'table9'"),
    (lambda: YawModel("newton-euler", "paper"), "pa_model", "use formulation 'cho2022'"),
    (lambda: YawModel("cho2022", pa_lever_arm=1.0), "pa_lever_arm", "set pa_model 'paper'"),
    (lambda: YawModel(friction_velocity=0.0), "friction_velocity", "positive regularisation velocity"),
    (lambda: Numerics("fast"), "numerics", "expected one of accurate, cho2022, got 'fast'"),
    (lambda: Numerics("accurate", method="euler"), "method", "expected one of auto, exact, rk4, got 'euler'"),
    (lambda: Numerics("cho2022", method="rk4"), "method", "expected one of implicit-euler, got 'rk4'"),
    (lambda: Numerics(dt=-1e-5), "dt", "positive time step"),
    (lambda: Numerics(checks=0), "checks", "positive number of checks"),
])
def test_options_name_the_option_the_value_and_the_choices(make, key, words):
    with pytest.raises(StageConfigError) as info:
        make()
    assert info.value.key == key
    assert words in str(info.value)


def test_string_forms_are_converted_once():
    assert YawModel.coerce("cho2022", pa_model="paper") == YawModel("cho2022", "paper")
    assert YawModel.coerce(None) == YawModel()
    model = YawModel("cho2022")
    assert YawModel.coerce(model) is model
    assert Numerics.coerce("cho2022") == Numerics("cho2022")
    assert Numerics.coerce(None, dt=1e-5) == Numerics(dt=1e-5)
    with pytest.raises(StageConfigError, match="expected a YawModel"):
        YawModel.coerce(3)
    assert str(model) == "cho2022" and repr(model) == "YawModel('cho2022')"
    assert repr(Numerics(dt=1e-5)) == "Numerics('accurate', dt=1e-05)"


def test_the_numerics_scheme_maps_onto_the_integrator():
    assert Numerics("cho2022").integrator() == Numerics("cho2022").integrator("auto") == "implicit-euler"
    assert Numerics().integrator() == "rk4" and Numerics().integrator("auto") == "auto"
    assert Numerics(method="exact").integrator() == "exact"
    assert Numerics("cho2022").damping_scale == CHO2022_DAMPING_SCALE and Numerics().damping_scale == 1.0
    assert Numerics().refines and not Numerics("cho2022").refines and not Numerics(check_convergence=False).refines


def test_paper_lever_arm_is_the_rail_spacing(no4):
    assert YawModel("cho2022").lever_arm(no4) is None
    assert YawModel("cho2022", "paper").lever_arm(no4) == 1.0  # rails at +-0.5 m
    assert YawModel("cho2022", "paper", pa_lever_arm=0.7).lever_arm(no4) == 0.7


def test_pack_has_named_columns_and_explicit_flags(no4):
    servo = no4.replace(drive=no4.drive.__class__(no4.drive.offset, "servo"))
    p = pack([no4, servo], YawModel("cho2022", "paper", lateral_mu_mg=False), "cho2022")
    assert p.flags.dtype == FLAGS and p.n == 2
    assert p.flags["formulation"].tolist() == [CHO2022, CHO2022]
    assert p.flags["servo"].tolist() == [False, True]
    assert p.flags["n_blocks"].tolist() == [4, 4]
    assert p.flags["pa_arm"].all() and not p.flags["lateral_mu_mg"].any() and p.flags["travel_in_lever_arms"].all()
    assert p.column("paw").tolist() == [1.0, 1.0]
    assert p.column("m")[0] == no4.mass and p.column("mu")[0] == no4.mu
    assert p.block_column("k")[0, :4].tolist() == [b.stiffness for b in no4.blocks]
    assert p.block_column("c")[0, 0] == no4.blocks[0].damping * CHO2022_DAMPING_SCALE
    assert not p.block_column("k")[0, 4:].any() and p.block_used()[0].tolist() == [True] * 4 + [False] * 12
    assert initial_state(p)[:, 2].tolist() == [no4.centre_of_stiffness[1]] * 2  # the cho2022 pole
    ne = pack(no4)
    assert ne.flags["formulation"][0] == NEWTON_EULER and not ne.flags["pa_arm"][0] and ne.open_loop()
    assert not p.open_loop()
    both = Packed.concat([ne, p.take([1])])
    assert both.n == 2 and both.flags["servo"].tolist() == [False, True]
    with pytest.raises(StageConfigError, match="unknown parameter column 'nb'"):
        p.column("nb")


def test_a_row_changed_by_name_changes_the_result(no4):
    p = pack(no4.with_study(fo=0.8))
    base = simulate_batch(p, 0.02, method="rk4", t_conv=0.02).yaw[0]
    q = p.copy()
    q.column("d")[:] = 0.0  # drive line through the geometric centre: less yaw
    assert abs(simulate_batch(q, 0.02, method="rk4", t_conv=0.02).yaw[0]) < abs(base)
    assert simulate_batch(p, 0.02, method="rk4", t_conv=0.02).yaw[0] == base  # the copy left the original alone


def test_simulate_batch_names_foreign_inputs():
    with pytest.raises(StageConfigError, match="expected kernel inputs from stagelab.lmstage.pack.pack"):
        simulate_batch(np.zeros((1, 122)), 0.01)


def test_results_are_frozen_with_a_dataset_a_plot_and_a_short_repr(no4):
    res = simulate(no4.with_study(fo=0.8), "cho2022", Numerics(check_convergence=False), t_end=0.02)
    assert repr(res).startswith("YawResult('cho2022-no4', cho2022, accurate: yaw ")
    with pytest.raises(AttributeError):
        res.yaw = 0.0
    ds = res.to_dataset()
    assert ds.theta.attrs["units"] == "rad" and ds.attrs["formulation"] == "cho2022" and ds.attrs["numerics"] == "accurate"
    assert ds.sizes["time"] == res.t.size
    fig = res.plot()
    assert fig.axes and fig.axes[0].get_ylabel() == "yaw angle [urad]"
    own = Figure()
    ax = own.add_subplot()
    assert res.plot(ax=ax) is own and ax.lines
    batch = simulate_batch(pack([no4, no4.with_study(cm=0.4)]), 0.01, record_every=5)
    assert repr(batch).startswith("BatchResult(2 designs, exact, dt ")
    bds = batch.to_dataset()
    assert bds.yaw.dims == ("design",) and bds.states.dims == ("design", "time", "state")
