"""Time steps of the yaw model: the public default step (docs/requests-lmstage.md item 6)."""

import sys

import numpy as np
import pytest

from stagelab.lmstage import default_step, load_lmstage, parameter_vector, simulate, simulate_batch
from stagelab.lmstage.simulate import CHO2022_DT, EXACT_DT_MAX, RK4_DT_MAX, stable_dt

SIM = sys.modules["stagelab.lmstage.simulate"]


def _rows(stage, formulation="newton-euler", **study):
    return parameter_vector(stage.with_study(**study), formulation)[None, :]


@pytest.mark.parametrize("method", ["auto", "rk4", "exact", "implicit-euler"])
@pytest.mark.parametrize("study", [{}, {"cs": 0.6, "damping": 0.0}, {"fo": 0.3, "mu": 0.05}])
def test_default_step_is_the_step_simulate_batch_takes(no4, method, study):
    p = _rows(no4, **study)
    res = simulate_batch(p, 0.002, method=method)
    assert default_step(p, method) == res.dt
    assert default_step(p[0], method) == res.dt  # a single row as a vector


def test_default_step_follows_the_stage_and_the_method(no4):
    soft = _rows(no4)
    stiff = parameter_vector(no4.replace(blocks=tuple(
        b.__class__(**{**b.__dict__, "stiffness": 16 * b.stiffness}) for b in no4.blocks)))[None, :]
    assert default_step(soft, "rk4") == RK4_DT_MAX
    assert default_step(stiff, "rk4") < default_step(soft, "rk4")  # 4x faster guide modes
    assert default_step(soft, "exact") == EXACT_DT_MAX
    assert default_step(soft, "implicit-euler") == CHO2022_DT
    assert default_step(soft, "auto") == default_step(soft, "exact")  # open loop: exact
    servo = parameter_vector(no4.replace(drive=no4.drive.__class__(no4.drive.offset, "servo")))[None, :]
    assert default_step(servo, "auto") == default_step(servo, "rk4")
    with pytest.raises(Exception, match="open-loop"):
        default_step(servo, "exact")


def test_rows_with_equal_default_steps_batch_bit_for_bit(no4):
    """Grouping designs by default_step reproduces single runs (what the sweep's dt_policy='design' needs)."""
    a, b = _rows(no4, cm=0.2), _rows(no4, cs=0.4, fo=0.5)
    assert default_step(a, "rk4") == default_step(b, "rk4") == default_step(np.vstack([a, b]), "rk4")
    both = simulate_batch(np.vstack([a, b]), 0.05, method="rk4", record_every=1)
    for i, row in enumerate((a, b)):
        alone = simulate_batch(row, 0.05, method="rk4", record_every=1)
        assert np.array_equal(alone.states[0], both.states[i])

