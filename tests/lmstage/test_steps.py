"""Time steps of the yaw model: the public default step and
the sub-stepped stiction at rest."""

import sys

import numpy as np
import pytest

from stagelab.errors import SimulationError
from stagelab.lmstage import Numerics, Packed, converge_batch, default_step, load, pack, simulate, simulate_batch, steps
from stagelab.lmstage.model import rhs
from stagelab.lmstage.options import CHO2022_DT
from stagelab.lmstage.steps import EXACT_DT_MAX, RK4_DT_MAX, default_steps, stable_dt

SIM = sys.modules["stagelab.lmstage.simulate"]


def _rows(stage, formulation="newton-euler", **study):
    return pack(stage.with_study(**study), formulation)


@pytest.mark.parametrize("method", ["auto", "rk4", "exact", "implicit-euler"])
@pytest.mark.parametrize("study", [{}, {"cs": 0.6, "damping": 0.0}, {"fo": 0.3, "mu": 0.05}])
def test_default_step_is_the_step_simulate_batch_takes(no4, method, study):
    p = _rows(no4, **study)
    res = simulate_batch(p, 0.002, method=method)
    assert default_step(p, method) == res.dt
    assert default_step(pack([no4.with_study(**study)]), method) == res.dt  # the same stage as a list of one


@pytest.mark.parametrize("method", ["auto", "rk4", "implicit-euler"])
def test_default_steps_give_each_row_its_step_alone(no4, method):
    rng = np.random.default_rng(5)
    stages = [no4.with_study(fo=rng.uniform(0, 1), cm=rng.uniform(0, 1), cs=rng.uniform(0, 0.9),
                             mu=rng.uniform(0.002, 0.2), damping=rng.choice([0.0, 2e3])) for _ in range(6)]
    stages.append(no4.replace(drive=no4.drive.__class__(no4.drive.offset, "servo")))
    p = pack(stages)
    alone = [default_step(p.take(slice(i, i + 1)), method) for i in range(p.n)]
    assert default_steps(p, method).tolist() == alone


def test_default_step_follows_the_stage_and_the_method(no4):
    soft = _rows(no4)
    stiff = pack(no4.replace(blocks=tuple(
        b.__class__(**{**b.__dict__, "stiffness": 16 * b.stiffness}) for b in no4.blocks)))
    assert default_step(soft, "rk4") == RK4_DT_MAX
    assert default_step(stiff, "rk4") < default_step(soft, "rk4")  # 4x faster guide modes
    assert default_step(soft, "exact") == EXACT_DT_MAX
    assert default_step(soft, "implicit-euler") == CHO2022_DT
    assert default_step(soft, "auto") == default_step(soft, "exact")  # open loop: exact
    servo = pack(no4.replace(drive=no4.drive.__class__(no4.drive.offset, "servo")))
    assert default_step(servo, "auto") == default_step(servo, "rk4")
    with pytest.raises(Exception, match="open-loop"):
        default_step(servo, "exact")


def test_rows_with_equal_default_steps_batch_bit_for_bit(no4):
    """Grouping designs by default_step reproduces single runs (what the sweep's dt_policy='design' needs)."""
    a, b = _rows(no4, cm=0.2), _rows(no4, cs=0.4, fo=0.5)
    assert default_step(a, "rk4") == default_step(b, "rk4") == default_step(Packed.concat([a, b]), "rk4")
    both = simulate_batch(Packed.concat([a, b]), 0.05, method="rk4", record_every=1)
    for i, row in enumerate((a, b)):
        alone = simulate_batch(row, 0.05, method="rk4", record_every=1)
        assert np.array_equal(alone.states[0], both.states[i])


# -- the regularised stiction at rest ---------------------------------------------------


@pytest.mark.parametrize("study", [{"mu": 0.1, "pa": 20e-6}, {"mu": 0.1, "pa": 20e-6, "cm": 0.3}, {"mu": 0.2}])
def test_stiction_no_longer_sets_the_step_and_the_result_is_unchanged(no4, study):
    """mu N / (m v_s) at rest used to set the RK4 step of the whole run; now it is sub-stepped near standstill.

    Reference: the whole profile at the old step (stiction-bound, no sub-steps needed). The sub-stepped
    run at the mechanical step agrees to 1e-5 of the peak yaw; halving its step changes it by < 1e-5.
    """
    st = no4.with_study(**study)
    p = pack(st)
    t_end = st.profile.duration
    old = stable_dt(p, st.profile.t_acc)  # the Jacobian bound with the stiction: the step without the stiction sub-steps
    new = default_step(p, "rk4")
    assert new == RK4_DT_MAX and new >= 8 * old
    every = int(round(new / old))
    ref = simulate_batch(p, t_end, dt=old, method="rk4", record_every=every)
    res = simulate_batch(p, t_end, method="rk4", record_every=1)
    half = simulate_batch(p, t_end, dt=new / 2, method="rk4", record_every=2)
    scale = np.max(np.abs(ref.states[0, :, 4]))
    assert np.max(np.abs(res.states[0, :, 4] - ref.states[0, :, 4])) < 1e-5 * scale
    assert np.max(np.abs(half.states[0, :, 4] - res.states[0, :, 4])) < 1e-5 * scale
    assert abs(res.settling_time[0] - ref.settling_time[0]) < 1e-6
    travel = np.max(np.abs(ref.states[0, :, 0]))
    assert np.max(np.abs(res.states[0, :, 0] - ref.states[0, :, 0])) < 1e-5 * travel


def test_stiction_substeps_are_what_keeps_the_result(no4, monkeypatch):
    """Without the sub-steps the same step misses the stiction at the start (> 1e-4 of the peak yaw)."""
    st = no4.with_study(mu=0.1, pa=20e-6, cm=0.3)
    p = pack(st)
    t_end = st.profile.duration
    old = stable_dt(p, st.profile.t_acc)
    ref = simulate_batch(p, t_end, dt=old, method="rk4", record_every=int(round(RK4_DT_MAX / old)))
    monkeypatch.setattr(SIM, "stiction_substeps", lambda inputs, dt, full, moving: (
        np.ones(inputs.n, dtype=np.int64), np.zeros(inputs.n)))
    plain = simulate_batch(p, t_end, method="rk4", record_every=1)
    scale = np.max(np.abs(ref.states[0, :, 4]))
    assert np.max(np.abs(plain.states[0, :, 4] - ref.states[0, :, 4])) > 1e-4 * scale


def test_stiction_substeps_leave_other_stages_bit_for_bit(no4):
    """Where the stiction is not the fastest mode (the paper's mu = 0.02, no PA) nothing changes:
    the default step and the result equal the plain RK4 at stable_dt."""
    for study in ({}, {"cs": 0.4, "cm": 0.2}):
        p = _rows(no4, **study)
        assert default_step(p, "rk4") == stable_dt(p, 0.1)
        full, moving = steps.row_omegas(p)
        n_sub, _ = steps.stiction_substeps(p, default_step(p, "rk4"), full, moving)
        assert n_sub.tolist() == [1]
    cho = _rows(no4, "cho2022", mu=0.2)  # no regularised stiction in Eq. (10)
    assert default_step(cho, "rk4") == stable_dt(cho, 0.1)


def test_stiction_bound_rows_batch_bit_for_bit(no4):
    """Sub-steps are per row: a stiction-bound row gives the same numbers alone and beside a plain one."""
    a, b = _rows(no4, cm=0.2), _rows(no4, cs=0.4, mu=0.1, pa=10e-6)
    assert default_step(a, "rk4") == default_step(b, "rk4") == default_step(Packed.concat([a, b]), "rk4")
    both = simulate_batch(Packed.concat([a, b]), 0.05, method="rk4", record_every=1)
    for i, row in enumerate((a, b)):
        alone = simulate_batch(row, 0.05, method="rk4", record_every=1)
        assert np.array_equal(alone.states[0], both.states[i])


def test_stagelab_yaw_simulate_at_the_mechanical_step_converges(no4):
    res = simulate(no4.with_study(mu=0.1, pa=20e-6))
    assert res.dt == RK4_DT_MAX and res.convergence["converged"]
    assert res.convergence["yaw_change"] < 1e-5


# -- the step-halving refinement as a public batch API ------------------------------------


def test_converge_batch_equals_simulate_row_by_row(no4):
    """Mixed designs (different default steps; one that refines: undamped guides) in one call,
    each bit for bit the single simulate() of stagelab yaw."""
    no3 = load("cho2022-no3")
    stages = [no4, no4.with_study(cs=0.6, mu=0.1, pa=20e-6), no3.with_study(damping=0.0), no4.with_study(fo=0.2)]
    prof = no4.profile
    p = pack(stages)
    t_dec = prof.t_acc + prof.t_cruise + prof.t_dec
    cb = converge_batch(p, prof.duration, t_conv=prof.t_acc, sample_times=[t_dec], keep_states=True)
    assert cb.converged.all()
    refined = False
    for i, st in enumerate(stages):
        one = simulate(st)
        assert cb.yaw[i] == one.yaw and cb.dt[i] == one.dt
        assert np.array_equal(cb.settling_time[i], one.settling_time, equal_nan=True)
        assert np.array_equal(cb.states[i][:, 4], one.theta)
        assert cb.change[i] == one.convergence["yaw_change"] and cb.dt_half[i] == one.convergence["dt_half"]
        assert cb.samples[i, 0, 4] == one.theta[int(round(t_dec / one.dt))]
        refined |= one.dt < default_step(p.take(slice(i, i + 1)), "rk4")
    assert refined  # the undamped No.3 refines its step, so the loop is exercised


def test_converge_batch_reports_what_did_not_converge(no4):
    p = pack(no4)
    cb = converge_batch(p, 0.02, t_conv=0.01, tol=1e-14, checks=2)
    assert not cb.converged[0] and cb.change[0] >= 1e-14
    assert cb.dt[0] == default_step(p, "rk4") / 2 and cb.dt_half[0] == cb.dt[0] / 2  # two checks, the finest pair
    with pytest.raises(SimulationError, match="when the step is halved"):
        simulate(no4, numerics=Numerics(tol=1e-16), t_end=0.02)


@pytest.mark.parametrize("formulation", ["newton-euler", "cho2022"])
def test_step_choice_jacobians_are_forward_differences_of_the_right_hand_side(no4, formulation):
    p = pack([no4.with_study(fo=0.8, cs=0.4), no4.with_study(fo=0.3, mu=0.05)], formulation)
    jac = steps._jacobians(p)
    assert jac.shape == (2, 4, 6, 6)
    for j in range(p.n):
        row, flags = p.params[j], p.flags[j]
        acc, tacc = p.column("acc")[j], p.column("tacc")[j]
        vmax = acc * tacc
        xend = 0.5 * vmax * tacc + vmax * p.column("tcruise")[j] + 0.5 * vmax * p.column("tdec")[j]
        z = np.zeros(6)
        z[2] = p.column("yp0")[j] if formulation == "cho2022" else 0.0
        z[:2] = (0.5 * xend, vmax)  # case 1: cruise at mid-travel
        z[4] = 1e-6
        f0, f1 = np.empty(6), np.empty(6)
        rhs(row, flags, 0.0, z, acc, f0)
        for c in range(6):
            h = 1e-7 * max(abs(z[c]), 1e-6)
            moved = z.copy()
            moved[c] += h
            rhs(row, flags, 0.0, moved, acc, f1)
            assert jac[j, 1, :, c].tolist() == ((f1 - f0) / h).tolist()
