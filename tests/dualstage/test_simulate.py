"""Tests of the [Pechgraber2025] closed-loop simulation (stagelab.dualstage.sim.simulate)."""

import dataclasses

import control as ct
import numpy as np
import pytest

from stagelab.control.sos import sos_step_py
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim._kernel import _drop_stale_cache
from stagelab.dualstage.sim.disturbances import DisturbanceSet, InterferometerNoise, SpindleForces, default_disturbances
from stagelab.dualstage.sim.controller_setup import control_setup, preload_sos_states
from stagelab.dualstage.sim.linear_loop import linear_closed_loop
from stagelab.dualstage.sim.result import summary
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import simulate
from stagelab.errors import SimulationError
from stagelab.signals import rms, spatial_psd

LINEAR = SimSettings(plant="linear", linear_regime="stiction", sensor_geometry="linear", structural_modes=(),
                     friction=False, coarse=False)


@pytest.fixture(scope="module")
def ctl(stage):
    return control_setup(stage)


def _q(ds):
    return np.column_stack([ds.y1.values, ds.y2.values, ds.theta.values])


def _python_control_loop(stage, ctl, fs=10_000.0):
    """The exact discrete closed loop built with python-control alone (not the simulator's helpers).

    Plant: the linear stiction model M q'' + D q' + K q = W F (Eq. (23)) as a
    continuous state space, sampled with ``control.c2d(..., "zoh")``. Controller:
    each SOS section as ``control.tf(b, a, dt)`` in series per decoupled channel,
    between the stiction transforms Tin = U^-1 and Tout = W_r^-1 U^-T. Measured
    pose q + S^-1 n (beam noise n). Inputs [r (3), n (3), f (3)], outputs
    [q (3), F (3)] with F = Tout C(Tin (r - q_m)) + f, deviations from the
    gravity equilibrium. Interconnected with ``control.interconnect``.
    """
    dt = 1.0 / fs
    lm = linear_model(stage, "stiction")
    Mi = np.linalg.inv(lm.M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ lm.K, -Mi @ lm.D]])
    B = np.vstack([np.zeros((3, 3)), Mi @ lm.W])
    pd = ct.c2d(ct.ss(A, B, np.hstack([np.eye(3), np.zeros((3, 3))]), np.zeros((3, 3))), dt, method="zoh")
    plant = ct.ss(pd.A, pd.B, pd.C, pd.D, dt, inputs=[f"F[{i}]" for i in range(3)],
                  outputs=[f"q[{i}]" for i in range(3)])
    chans = []
    for c in range(3):
        g = None
        for s in ctl.sos[c]:
            sec = ct.ss(ct.tf(s[:3], s[3:], dt))
            g = sec if g is None else ct.series(g, sec)
        chans.append(g)
    C3 = ct.append(*chans)
    Tin, Tout = ctl.Tin[0], ctl.Tout[0]
    K = ct.ss(C3.A, C3.B @ Tin, Tout @ C3.C, Tout @ C3.D @ Tin, dt,
              inputs=[f"e[{i}]" for i in range(3)], outputs=[f"u[{i}]" for i in range(3)])
    Sinv = np.linalg.inv(stage.interferometer_matrix())
    nmap = ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), Sinv, dt,
                 inputs=[f"n[{i}]" for i in range(3)], outputs=[f"nq[{i}]" for i in range(3)])
    sum_e = ct.summing_junction(inputs=["r", "-q", "-nq"], output="e", dimension=3, dt=dt)
    sum_F = ct.summing_junction(inputs=["u", "f"], output="F", dimension=3, dt=dt)
    names = [f"{s}[{i}]" for s in ("r", "n", "f") for i in range(3)]
    return ct.interconnect([plant, K, nmap, sum_e, sum_F], inplist=names, inputs=names,
                           outlist=[f"q[{i}]" for i in range(3)] + [f"F[{i}]" for i in range(3)],
                           outputs=[f"q[{i}]" for i in range(3)] + [f"F[{i}]" for i in range(3)], dt=dt)


@pytest.fixture(scope="module")
def pc_loop(stage, ctl):
    return _python_control_loop(stage, ctl)


def test_linear_plant_matches_exact_zoh_closed_loop(stage, ctl, pc_loop):
    """Disturbances off, linear stiction plant: RK4 kernel == python-control's exact ZOH loop to 1e-6 relative."""
    traj = tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=1e-5, t_dwell=0.05)
    ds = simulate(stage, traj, disturbances=False, settings=LINEAR, control=ctl).to_dataset()
    assert np.abs(np.linalg.eigvals(pc_loop.A)).max() < 1.0
    u = np.zeros((9, traj.n))
    u[:3] = traj.q_ref.T
    u[6:] = (traj.f_ff_dec @ ctl.Tout[0].T).T
    z = ct.forced_response(pc_loop, U=u).outputs.T
    q = _q(ds)
    assert np.abs(z[:, :3]).max() > 1e-6  # the steps move the platform
    rel = np.abs(q - z[:, :3]).max(axis=0) / np.abs(z[:, :3]).max(axis=0)
    assert np.all(rel < 1e-6), rel
    F = np.column_stack([ds.F_a, ds.F_b, ds.F_c])
    F0 = F[0] - z[0, 3:]  # the gravity preload
    assert np.abs(F - F0 - z[:, 3:]).max() / np.abs(z[:, 3:]).max() < 1e-6


def test_linear_closed_loop_helper_equals_python_control(stage, ctl, pc_loop):
    """simulate.linear_closed_loop (used by the benchmark) has the same stationary noise response."""
    cov = np.zeros((9, 9))
    cov[3:6, 3:6] = np.eye(3)
    P = linear_closed_loop(stage, ctl).output_covariance(cov)
    assert np.sqrt(np.diag(P)[:3]) == pytest.approx(np.sqrt(np.diag(_pc_covariance(pc_loop, 1.0))[:3]), rel=1e-6)


@pytest.fixture(scope="module")
def pc_noise_cov(pc_loop):
    return _pc_covariance(pc_loop, 5e-9)


def _pc_covariance(cl, sigma):
    """Stationary output covariance of the python-control loop for white beam noise of rms ``sigma`` [m]."""
    Bn, Dn = cl.B[:, 3:6], cl.D[:, 3:6]
    # P = sum_k A^k Q A^kT directly (impulse-response energy), 6 s of samples: the slowest pole
    # (|z| = 0.9982) has decayed by e^-33. scipy's solve_discrete_lyapunov is 7 % off on this realisation.
    X = Bn.copy()
    P = sigma**2 * Dn @ Dn.T
    for _ in range(60_000):
        Y = cl.C @ X
        P += sigma**2 * Y @ Y.T
        X = cl.A @ X
    return P


def test_static_equilibrium_with_gravity_preload(stage, ctl):
    ds = simulate(stage, tr.static(0.05), disturbances=False, control=ctl).to_dataset()
    assert float(np.abs(_q(ds)).max()) < 1e-12
    # the actuators hold the gravity torque m_p g y_g from the first sample
    assert float(ds.F_b[0]) == pytest.approx(float(ds.F_b[-1]), rel=1e-9)
    assert abs(float(ds.F_b[0])) > 0.1


def test_substep_halving_changes_result_below_one_percent(stage, ctl):
    traj = tr.traverse(0.02, stop=0.04, t_pre=0.05, t_post=0.05)
    e = []
    for n_sub in (1, 2):
        ds = simulate(stage, traj, disturbances=False, control=ctl, settings=SimSettings(n_sub=n_sub)).to_dataset()
        e.append(ds.eps_m_true.values)
    assert np.abs(e[1] - e[0]).max() < 0.01 * np.abs(e[1]).max()


def test_substep_halving_at_100mm_s_from_the_automatic_choice(stage, ctl):
    """At 100 mm/s the bristle rate needs 5 substeps (chosen automatically); halving them changes < 1 %."""
    traj = tr.traverse(0.1, stop=0.1, t_pre=0.05, t_post=0.05)
    auto = simulate(stage, traj, disturbances=False, control=ctl).to_dataset()
    assert auto.attrs["n_sub"] == 5
    fine = simulate(stage, traj, disturbances=False, control=ctl, settings=SimSettings(n_sub=10)).to_dataset()
    a, f = auto.eps_m_true.values, fine.eps_m_true.values
    assert np.abs(f - a).max() < 0.01 * np.abs(f).max()
    # too few substeps: the stiff bristle states blow up, reported as an error, never as NaN
    with pytest.raises(SimulationError):
        simulate(stage, traj, disturbances=False, control=ctl, settings=SimSettings(n_sub=1))


def test_undisturbed_traverse_has_sub_micrometre_constant_velocity_error(stage, ctl):
    # the first 100 mm of the 0.7 m traverse: the acceleration, 8 s at 10 mm/s and the stop (the largest
    # error, 0.04 um, is the same over the first 50 mm and the first 100 mm)
    ds = simulate(stage, tr.traverse(0.01, stop=0.1), disturbances=False, control=ctl).to_dataset()
    assert ds.sizes["t"] == 130_001
    m = ds.measuring.values.astype(bool)
    assert float(np.abs(ds.eps_m_abs_true.values[m]).max()) < 1e-6
    assert float(ds.gamma.max()) == pytest.approx(1.0)


def test_static_interferometer_noise_matches_closed_loop_prediction(stage, ctl, pc_noise_cov):
    """Beam noise only, static hold: rms of translation and pitch = the closed-loop noise sensitivity."""
    sigma = 5e-9
    dset = DisturbanceSet((InterferometerNoise("interferometer_noise", rms=sigma),))
    traj = tr.static(3.0, t_settle=0.2)
    ds = simulate(stage, traj, disturbances=dset, settings=LINEAR, control=ctl, seed=3).to_dataset()
    P = pc_noise_cov
    m = ds.measuring.values.astype(bool)
    y = 0.5 * (ds.y1.values + ds.y2.values)
    pred_y = np.sqrt(0.25 * (P[0, 0] + 2 * P[0, 1] + P[1, 1]))
    pred_th = np.sqrt(P[2, 2])
    assert rms(y[m]) == pytest.approx(pred_y, rel=0.08)
    assert rms(ds.theta.values[m]) == pytest.approx(pred_th, rel=0.08)


def test_nonlinear_static_noise_close_to_linear_prediction(stage, ctl, pc_noise_cov):
    sigma = 5e-9
    dset = DisturbanceSet((InterferometerNoise("interferometer_noise", rms=sigma),))
    ds = simulate(stage, tr.static(2.0, t_settle=0.2), disturbances=dset, control=ctl, seed=4,
                  settings=SimSettings(structural_modes=())).to_dataset()
    P = pc_noise_cov
    m = ds.measuring.values.astype(bool)
    assert rms(ds.theta.values[m]) == pytest.approx(np.sqrt(P[2, 2]), rel=0.15)


def test_same_seed_identical_other_seed_different(stage, ctl):
    dset = default_disturbances({"spindle": 0.5, "frame": 0.3, "actuator_noise": 0.01})
    traj = tr.traverse(0.05, stop=0.03, t_pre=0.02, t_post=0.02)
    a = simulate(stage, traj, disturbances=dset, seed=7, control=ctl).to_dataset()
    b = simulate(stage, traj, disturbances=dset, seed=7, control=ctl).to_dataset()
    c = simulate(stage, traj, disturbances=dset, seed=8, control=ctl).to_dataset()
    assert np.array_equal(a.eps_m.values, b.eps_m.values)
    assert not np.array_equal(a.eps_m.values, c.eps_m.values)
    assert a.attrs["seed"] == 7 and a.attrs["stage"] == "pechgraber2025"


def test_saturation_is_detected(stage, ctl):
    with pytest.raises(SimulationError, match="saturation"):
        simulate(stage, tr.static(0.01), disturbances=False, control=ctl,
                 settings=SimSettings(force_limit=0.5))  # below the gravity preload (1.58 N on F_b)


def test_saturation_clip_runs(stage, ctl):
    ds = simulate(stage, tr.static(0.01), disturbances=False, control=ctl,
                  settings=SimSettings(force_limit=1.6, saturation="clip")).to_dataset()
    assert float(np.abs(ds.F_b).max()) <= 1.6 + 1e-12


def test_unstable_controller_is_detected(stage, ctl):
    bad = dataclasses.replace(ctl, sos=ctl.sos.copy())
    bad.sos[:, 0, :3] *= -1.0  # positive feedback
    dset = DisturbanceSet((InterferometerNoise("interferometer_noise", rms=1e-9),))
    with pytest.raises(SimulationError, match="unstable|non-finite"):
        simulate(stage, tr.static(2.0), disturbances=dset, control=bad,
                 settings=SimSettings(structural_modes=(), saturation="clip"))


def test_spindle_mode_follows_pusher(stage, ctl):
    traj = tr.traverse(0.01, stop=0.03, t_pre=0.05, t_post=0.05)
    ds = simulate(stage, traj, mode="spindle", disturbances=False, control=ctl).to_dataset()
    # platform pressed on the pusher: follows the reference within the contact compliance
    assert float(np.abs(ds.y1 - ds.y_ref).max()) < 50e-6
    assert ds.attrs["mode"] == "spindle"


def test_preload_sos_states_gives_constant_output(ctl):
    sos = ctl.sos[0]
    zi = preload_sos_states(sos, 2.5)
    ys = [sos_step_py(sos, zi, 0.0) for _ in range(50)]
    assert np.allclose(ys, 2.5, rtol=1e-12)


def test_open_loop_forces_step_matches_linear_static_deflection(stage, ctl):
    """Open loop, a small F_b step below stiction: the platform settles at K_st^-1 W f (carts held)."""
    traj = tr.static(3.0)
    f = np.zeros((traj.n, 3))
    f[traj.t >= 0.1, 1] = 0.2
    ds = simulate(stage, traj, disturbances=False, control=ctl, open_loop_forces=f,
                  settings=SimSettings(structural_modes=())).to_dataset()
    assert ds.attrs["open_loop"] == 1
    expect = linear_model(stage, "stiction").static_deflection([0.0, 0.2, 0.0])
    got = np.array([ds.y1.values[-1], ds.y2.values[-1], ds.theta.values[-1]])
    # the carts sit on LuGre bristles (sigma0 in series with k1): a few % softer than the held-cart model
    assert got == pytest.approx(expect, rel=0.1)


def test_spindle_mode_contact_loss_is_detected(stage, ctl):
    # without the pressing current the gravity preload alone pulls actuators A and C off the pusher
    with pytest.raises(SimulationError, match="contact lost"):
        simulate(stage, tr.static(0.01), mode="spindle", disturbances=False, control=ctl,
                 settings=SimSettings(spindle_current=0.0))


def test_spatial_spectrum_peaks_at_pitch_harmonics(stage, ctl):
    """Fig. 12 (right): errors periodic in distance appear at multiples of 1/p at any velocity."""
    dset = DisturbanceSet((SpindleForces("spindle", amplitude=0.5, orders=(1.0, 2.0), relative=(0.0, 1.0)),))
    for v in (0.02, 0.05):
        ds = simulate(stage, tr.traverse(v, stop=0.12, t_pre=0.05, t_post=0.05), disturbances=dset, control=ctl,
                      settings=SimSettings(structural_modes=()), seed=1).to_dataset()
        m = ds.measuring.values.astype(bool)
        sp = spatial_psd(ds.y_ref.values[m], ds.eps_m.values[m], dx=2.5e-5, nperseg=4000)  # 10 /m bins
        assert sp.peak(f_min=50.0) == pytest.approx(2 / stage.pitch, rel=0.03)


def test_record_every_and_chunks_do_not_change_the_result(stage, ctl):
    dset = default_disturbances({"spindle": 0.5, "actuator_noise": 0.05})
    traj = tr.traverse(0.05, stop=0.025, t_pre=0.02, t_post=0.02)
    full = simulate(stage, traj, disturbances=dset, control=ctl, seed=5).to_dataset()
    thin = simulate(stage, traj, disturbances=dset, control=ctl, seed=5,
                    settings=SimSettings(record_every=10, chunk=777)).to_dataset()
    assert thin.sizes["t"] == (traj.n + 9) // 10
    assert np.array_equal(thin.y1.values, full.y1.values[::10])
    assert np.array_equal(thin.F_b.values, full.F_b.values[::10])


def test_fig10_large_step_error_is_cart_breakaway(stage, ctl):
    """Fig. 10 at 1e-4 m sqrt(kg): the ~15 % error is the carts breaking away, not saturation or feed-forward.

    The flexure force on the carts k1 |y - yc| (2.4-2.6 N at 52-55 um deflection) exceeds the
    assumed Coulomb level r_c = 2 N and reaches the stiction level r_s = 2.5 N, so the carts
    break away and slide tens of um (at 5e-5: 1.4 N, presliding only). The linear stiction loop (carts held)
    gives the same relative error at both sizes (feed-forward and controller are linear), and
    doubling r_c, r_s brings the nonlinear error back to the 5e-5 value.
    """
    rel = {}
    for size in (5e-5, 1e-4):
        traj = tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=size)
        lin = simulate(stage, traj, disturbances=False, control=ctl, settings=LINEAR).to_dataset()
        rel[size] = summary(lin)["step_error_rel_max"]
    assert rel[1e-4] == pytest.approx(rel[5e-5], rel=1e-6) and rel[1e-4] < 0.01
    traj = tr.steps(ctl.U_st, ctl.D_dec_st, ctl.K_dec_st, size=1e-4)
    ds = simulate(stage, traj, disturbances=False, control=ctl).to_dataset()
    F = np.column_stack([ds.F_a, ds.F_b, ds.F_c])
    assert float(np.abs(F).max()) < 0.5 * stage.F_max  # far from saturation
    assert summary(ds)["step_error_rel_max"] > 0.05
    assert float(np.abs(ds.yc1).max()) > 10e-6  # gross sliding (presliding is sigma0^-1 r_s = 2.5 um)
    flex = max(float(np.abs(ds.y1 - ds.yc1).max()), float(np.abs(ds.y2 - ds.yc2).max())) * stage.k1
    assert flex > stage.friction.r_c and flex > 0.95 * stage.friction.r_s
    stiff = dataclasses.replace(stage, friction=dataclasses.replace(stage.friction, r_c=4.0, r_s=5.0))
    ds2 = simulate(stiff, traj, disturbances=False, control=ctl).to_dataset()
    assert summary(ds2)["step_error_rel_max"] < 0.025
    assert float(np.abs(ds2.yc1).max()) < 6e-6


def test_numba_cache_dropped_when_the_compiled_model_changes(tmp_path, monkeypatch, kernel_cache_kept_while_unchanged):
    """The kernel's cache (keyed by numba on _kernel.py only) is deleted when _generated.py, kernels.py or pack.py change."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    here = tmp_path / "sim"
    here.mkdir()
    (here / "pack.py").write_text("layout 1")
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "_generated.py").write_text("v1")
    (tmp_path / "model" / "kernels.py").write_text("k")
    cached = kernel_cache_kept_while_unchanged(_drop_stale_cache, here, "_kernel.run_chunk-300.py311.nbi",
                                               "model.cpython-311.pyc")
    (tmp_path / "model" / "_generated.py").write_text("v2")  # regenerated model
    assert _drop_stale_cache(here) and not cached.exists()
    cached.write_text("x")
    (here / "pack.py").write_text("layout 2")  # other input groups or layout constants
    assert _drop_stale_cache(here) and not cached.exists()
    alt = tmp_path / "numba_cache" / "stagelab_dualstage_sim"
    alt.mkdir(parents=True)
    (alt / "_kernel.run_chunk-300.py311.1.nbc").write_text("x")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba_cache"))
    (tmp_path / "model" / "kernels.py").write_text("k2")
    assert _drop_stale_cache(here) and not any(alt.iterdir())
