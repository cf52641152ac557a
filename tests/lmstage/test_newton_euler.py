"""Physical-property and numerical tests of the newton-euler formulation (the default)."""

from dataclasses import replace

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.lmstage import Numerics, load, pack, simulate, simulate_batch, yaw_metrics
from stagelab.lmstage.lsoda import solve_ivp_reference
from stagelab.lmstage.metrics import yaw_error
from stagelab.lmstage.pack import initial_state
from stagelab.physics.profiles import Trapezoidal

HELD = Trapezoidal(9.8, 0.1, 0.0, 0.0, 0.0)


def static_yaw(stage):
    """theta = m a (d - y_c) / sum k_n x_n^2 (symmetric block layout)."""
    return stage.mass * stage.profile.acceleration * (stage.drive.offset - stage.platform.centre_of_mass[1]) / stage.yaw_stiffness


@pytest.mark.parametrize("fo,cm", [(0.8, 0.0), (0.5, 0.2), (0.2, -0.4)])
def test_static_limit(no4, fo, cm):
    stage = no4.with_study(fo=fo, cm=cm, mu=0.0)
    res = simulate(stage, profile=HELD)
    assert res.yaw == pytest.approx(static_yaw(stage), rel=0.02)


def test_static_limit_six_blocks_arbitrary_positions(no4):
    extra = [replace(no4.blocks[0], name="5", x=0.1), replace(no4.blocks[2], name="6", x=-0.05, y=-0.2)]
    stage = no4.replace(blocks=no4.blocks + tuple(extra)).with_study(mu=0.0)
    # blocks no longer symmetric: check against the static solution of the 2x2 (y, theta) system
    k = np.array([b.stiffness for b in stage.blocks])
    x = np.array([b.x for b in stage.blocks])
    F = stage.mass * 9.8
    K = np.array([[k.sum(), -(k * x).sum()], [-(k * x).sum(), (k * x * x).sum()]])
    yc = stage.platform.centre_of_mass[1]
    # lateral: sum F_y = m y_cm'' = 0 ; moment about the CM with the inertial term
    y, th = np.linalg.solve(K, [0.0, F * (stage.drive.offset - yc)])
    res = simulate(stage, profile=HELD)
    assert res.yaw == pytest.approx(th, rel=0.02)


def test_zero_yaw_when_drive_line_through_cm(no4):
    ref = simulate(no4.with_study(mu=0.0), profile=HELD).yaw
    for cm in (0.8, 0.3):
        res = simulate(no4.with_study(fo=cm, cm=cm, mu=0.0), profile=HELD)
        assert abs(res.yaw) < 1e-6 * abs(ref)
        assert np.max(np.abs(res.theta)) < 1e-6 * abs(ref)


@pytest.mark.parametrize("formulation", ["newton-euler"])
def test_antisymmetry_fo(no4, formulation):
    a = simulate(no4.with_study(fo=0.6), formulation)
    b = simulate(no4.with_study(fo=-0.6), formulation)
    assert np.allclose(a.theta, -b.theta, rtol=0, atol=1e-9 * np.max(np.abs(a.theta)))


@pytest.mark.parametrize("method", ["exact", "rk4"])
@pytest.mark.parametrize("formulation", ["newton-euler", "cho2022"])
def test_agrees_with_solve_ivp(no4, formulation, method):
    """Both integrators (batch default 'exact', and 'rk4' of simulate / stagelab yaw) against LSODA, 1e-3 relative."""
    stage = no4.with_study(cs=0.4, cm=0.2)
    prof = Trapezoidal(9.8, 0.05, 0.02, 0.03, 0.0)
    p = pack(stage, formulation, profile=prof)
    res = simulate_batch(p, 0.1, method=method, record_every=1)
    every = max(1, int(round(0.5e-3 / res.dt)))
    t = res.t
    ref = solve_ivp_reference(p, 0.1, t[::every], rtol=1e-10, atol=1e-14)
    th = res.states[0, ::every, 4]
    scale = np.max(np.abs(ref[4]))
    assert np.max(np.abs(th - ref[4])) / scale < 1e-3


def test_convergence_under_step_halving(no4):
    p = pack(no4)
    errs = []
    dt0 = 4e-5
    fine = simulate_batch(p, 0.1, dt=dt0 / 16, method="rk4", record_every=16).states[0, :, 4]
    for k in (1, 2, 4):
        th = simulate_batch(p, 0.1, dt=dt0 / k, method="rk4", record_every=k).states[0, :, 4]
        errs.append(np.max(np.abs(th - fine)))
    assert errs[0] > errs[1] > errs[2]
    order = np.log2(errs[0] / errs[1])
    assert order > 3.0  # RK4


def test_simulate_reports_convergence(no4):
    res = simulate(no4)
    assert res.convergence["converged"]
    assert res.convergence["yaw_change"] < 1e-4


def test_servo_drive_tracks_and_yaws_like_open_loop(no4):
    servo = no4.replace(drive=replace(no4.drive, mode="servo", bandwidth=2 * np.pi * 50))
    a = simulate(no4)
    b = simulate(servo)
    _, _, x_ref = no4.profile(b.t)
    assert np.max(np.abs(b.x - x_ref)) < 1e-3
    # the servo also pushes against friction (mu (m g + sum |R_n|) ~ 5 % of m a): more yaw
    assert a.yaw < b.yaw < 1.1 * a.yaw


def test_batch_matches_single(no4):
    stages = [no4.with_study(cs=c) for c in (0.0, 0.5, 1.0)]
    rows = pack(stages)
    batch = simulate_batch(rows, 0.1)
    for s, y in zip(stages, batch.yaw):
        assert simulate(s, numerics=Numerics(check_convergence=False, dt=batch.dt, method="exact"), t_end=0.1).yaw == pytest.approx(y, rel=1e-12)


@pytest.mark.parametrize("cs,cm", [(0.0, 0.0), (1.0, 0.0), (0.6, 0.4)])
def test_exact_discretisation_matches_rk4(no4, cs, cm):
    """method='exact' (the batch default for newton-euler, open loop) against fine RK4 over 0.3 s."""
    p = pack(no4.with_study(cs=cs, cm=cm))
    ex = simulate_batch(p, 0.3, method="exact", record_every=1)
    rk = simulate_batch(p, 0.3, method="rk4", dt=ex.dt / 16, record_every=16)
    scale = np.max(np.abs(rk.states[0, :, 4]))
    assert np.max(np.abs(ex.states[0, :, 4] - rk.states[0, :, 4])) / scale < 1e-3
    assert ex.yaw[0] == pytest.approx(rk.yaw[0], rel=1e-4)
    assert ex.settling_time[0] == pytest.approx(rk.settling_time[0], abs=0.5e-3)


def test_exact_discretisation_converges(no4):
    p = pack(no4.with_study(cs=1.0))
    ref = simulate_batch(p, 0.2, method="rk4", dt=1.25e-4 / 32, record_every=32).states[0, :, 4]
    errs = []
    for k in (1, 2, 4):
        th = simulate_batch(p, 0.2, method="exact", dt=1.25e-4 / k, record_every=k).states[0, :, 4]
        errs.append(np.max(np.abs(th - ref)))
    assert errs[0] > errs[1] > errs[2]
    assert np.log2(errs[0] / errs[2]) / 2 > 1.5  # second order in the held friction


def test_exact_needs_open_loop(no4):


    servo = no4.replace(drive=replace(no4.drive, mode="servo"))
    with pytest.raises(StageConfigError):
        simulate_batch(pack(servo, "cho2022"), 0.1, method="exact")


@pytest.mark.parametrize("cs,cm", [(0.0, 0.0), (1.0, 0.0), (0.6, 0.4)])
def test_cho2022_exact_oscillator_matches_rk4(no4, cs, cm):
    """cho2022 with method='exact' (yaw oscillator solved in closed form per step) against fine RK4 of Eq. (10)."""
    p = pack(no4.with_study(cs=cs, cm=cm, pa=5e-6), "cho2022")
    ex = simulate_batch(p, 0.3, method="exact", record_every=1)
    rk = simulate_batch(p, 0.3, method="rk4", dt=ex.dt / 10, record_every=10)
    scale = np.max(np.abs(rk.states[0, :, 4]))
    assert np.max(np.abs(ex.states[0, :, 4] - rk.states[0, :, 4])) / scale < 1e-4
    assert ex.settling_time[0] == pytest.approx(rk.settling_time[0], abs=0.2e-3, nan_ok=True)


def test_yaw_metrics_matches_cli_numbers(no4):
    stages = [no4.with_study(cm=c) for c in (0.0, 0.4)]
    out = yaw_metrics(stages)
    for s, y, e, st in zip(stages, out["yaw_urad"], out["yaw_error_um"], out["settling_ms"]):
        single = simulate(s)
        assert y == pytest.approx(single.yaw * 1e6, rel=1e-4)
        assert e == pytest.approx(yaw_error(s, single.yaw) * 1e6, rel=1e-4)
        assert st == pytest.approx(single.settling_time * 1e3, abs=0.05)


def test_servo_closes_the_loop_at_its_stated_bandwidth(no4):
    """drive.mode = "servo": the position error obeys e'' + 2 zeta w_b e' + w_b^2 e = 0.

    With the drive line through the centre of mass and no friction the servo sees a
    pure mass, so an initial position error of 1 mm decays as the second-order loop
    with natural frequency w_b = 2 pi f_b (the stated bandwidth; |T(j w_b)| = 1/(2 zeta)).
    """
    fb, zeta = 20.0, 0.7
    stage = no4.with_study(fo=0.0, cm=0.0, mu=0.0)
    stage = stage.replace(drive=replace(stage.drive, mode="servo", bandwidth=2 * np.pi * fb, damping_ratio=zeta))
    p = pack(stage)
    z0 = initial_state(p)
    z0[0, 0] = 1e-3
    res = simulate_batch(p, 0.1, z0=z0, record_every=1)
    assert res.method == "rk4"
    _, _, x_ref = stage.profile(res.t)
    e = x_ref - res.states[0, :, 0]
    wb = 2 * np.pi * fb
    wd = wb * np.sqrt(1 - zeta**2)
    e0 = -1e-3
    expected = e0 * np.exp(-zeta * wb * res.t) * (np.cos(wd * res.t) + zeta * wb / wd * np.sin(wd * res.t))
    assert np.max(np.abs(e - expected)) < 1e-6 * abs(e0)
    assert np.max(np.abs(res.states[0, :, 4])) < 1e-12  # no yaw: the drive acts through the centre of mass


def test_servo_bandwidth_in_the_stage_file():
    st = load("cho2022-no4", ["drive.mode=servo", "drive.bandwidth=50 Hz", "drive.damping_ratio=0.8"])
    assert st.drive.bandwidth == pytest.approx(2 * np.pi * 50) and st.drive.damping_ratio == 0.8
    p = pack(st)
    assert p.flags["servo"][0] and p.column("wb")[0] == pytest.approx(2 * np.pi * 50)
