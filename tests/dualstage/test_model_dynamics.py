"""Properties of the nonlinear [Pechgraber2025] Eq. (21) model and its linearisations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_

from stagelab.dualstage import linear_matrices_from_vector, linear_model, load, stiction_matrices

from stagelab.dualstage.model import equations as model
from stagelab.dualstage.model.analysis import fd_linearisation, gravity_preload_effect, modes, reduce_linearisation
from stagelab.dualstage import IDENT_PARAM_NAMES
from stagelab.dualstage.model.analysis import linearisation_check
from stagelab.dualstage.model.analysis import modal_analysis


small = st_.floats(-2e-3, 2e-3)
rate = st_.floats(-0.2, 0.2)


@settings(max_examples=30, deadline=None)
@given(st_.lists(small, min_size=5, max_size=5))
def test_mass_matrix_symmetric_positive_definite(q):
    s = load("pechgraber2025")
    M = model.mass_matrix(s, q)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.parametrize("regime", ["stiction", "sliding", "full"])
def test_linear_matrices_symmetric(stage, regime):
    lm = linear_model(stage, regime)
    for X in (lm.M, lm.K, lm.D):
        np.testing.assert_allclose(X, X.T, rtol=0, atol=1e-12 * np.abs(X).max())
    assert np.all(np.linalg.eigvalsh(lm.M) > 0)


def test_static_deflection_equals_K_inverse_W_f(stage):
    """Integrate the stiction model to rest under constant forces: q -> K^-1 W f."""
    from scipy.integrate import solve_ivp

    lm = linear_model(stage, "stiction")
    f = np.array([1.0, -0.5, 2.0])
    A, Bm, _, _ = lm.state_matrices()
    sol = solve_ivp(lambda t, x: A @ x + Bm @ f, (0, 20.0), np.zeros(6), method="LSODA", rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(sol.y[:3, -1], lm.static_deflection(f), rtol=1e-5)
    # and the nonlinear model (carts held) has the same static balance to first order
    q = np.zeros(5)
    q[[0, 2, 4]] = lm.static_deflection(f * 1e-3)
    f0, _ = model.gravity_preload(stage)
    r = model.potential_gradient(stage, q) - model.generalized_forces(stage, q, f0 + f * 1e-3)
    assert np.abs(r[[0, 2, 4]]).max() < 1e-6 * np.abs(lm.W @ f * 1e-3).max()


@pytest.mark.parametrize("regime", ["stiction", "sliding"])
def test_fd_linearisation_equals_symbolic(stage, regime):
    M5, D5, K5, W5 = fd_linearisation(stage)
    rv = stage.friction.r_v
    got = reduce_linearisation(M5, D5, K5, W5, regime, r_v=rv, m_c=stage.m_c)
    want = linear_matrices_from_vector(stage.param_vector(), regime, r_v=rv)
    for name, a, b in zip("MDKW", got, want):
        scale = np.abs(b).max()
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9 * scale, err_msg=name)


def test_fd_linearisation_full_model(stage):
    got = fd_linearisation(stage)
    want = linear_matrices_from_vector(stage.param_vector(), "full")
    for name, a, b in zip("MDKW", got, want):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9 * np.abs(b).max(), err_msg=name)


def test_energy_conserved_undamped_frictionless(stage):
    from scipy.integrate import solve_ivp

    s = stage.replace(d1=0.0, d2=0.0, d3=0.0)
    q0 = np.array([0.4e-3, -0.2e-3, -0.3e-3, 0.1e-3, 2e-3])
    qd0 = np.array([5e-3, -2e-3, 1e-3, 3e-3, -0.02])
    fun = model.ode(s)
    # 0.25 s: theta already swings through its full 1.5 mrad range (the same as over 1 s)
    sol = solve_ivp(fun, (0.0, 0.25), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-11, atol=1e-14,
                    t_eval=np.linspace(0, 0.25, 21))
    assert sol.success
    E = np.array([sum(model.energy(s, x[:5], x[5:])) for x in sol.y.T])
    T0 = model.energy(s, q0, qd0)[0]
    assert np.abs(E - E[0]).max() < 1e-8 * T0
    # the motion is not trivial: theta swings
    assert np.ptp(sol.y[4]) > 1e-3


def test_energy_decays_with_positive_damping(stage):
    from scipy.integrate import solve_ivp

    s = stage.replace(d1=5.0)  # D_full positive semidefinite, no external forces
    x0 = np.concatenate([[1e-4, 0, -1e-4, 0, 1e-3], np.zeros(5)])
    sol = solve_ivp(model.ode(s), (0.0, 0.5), x0, method="DOP853", rtol=1e-10, atol=1e-14,
                    t_eval=np.linspace(0, 0.5, 51))
    E = np.array([sum(model.energy(s, x[:5], x[5:])) for x in sol.y.T])
    assert np.all(np.diff(E) <= 1e-12 * abs(E).max())
    assert E[-1] < E[0]


def test_numba_kernels_match_python(stage):
    kernels = pytest.importorskip("stagelab.dualstage.model.kernels")
    p = stage.param_vector()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.normal(0, 1e-3, 5)
        qd = rng.normal(0, 1e-2, 5)
        u = rng.normal(0, 2, 5)
        want = model.rhs(stage, q, qd, u[:3], u[3:])
        got = kernels.accelerations(p, q, qd, u, np.empty(5))
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_rk4_kernel_converges(stage):
    kernels = pytest.importorskip("stagelab.dualstage.model.kernels")
    from scipy.integrate import solve_ivp

    p = stage.param_vector()
    x0 = np.concatenate([[1e-4, 0, -1e-4, 0, 1e-3], np.zeros(5)])
    u = np.array([1.0, 0.5, -0.2, 0.0, 0.0])
    ref = solve_ivp(model.ode(stage, f_act=u[:3]), (0, 0.05), x0, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
    x = x0.copy()
    out = np.empty(10)
    for _ in range(500):
        kernels.rk4_step(p, x, u, 1e-4, out)
        x[:] = out
    np.testing.assert_allclose(x[:5], ref[:5], rtol=1e-6, atol=1e-12)


def test_gravity_preload(stage):
    f0, torque = model.gravity_preload(stage)
    assert torque == pytest.approx(stage.m_p * stage.g * stage.y_g, rel=1e-12)
    # q = 0 is an equilibrium under f0 (carts held)
    r = model.potential_gradient(stage, np.zeros(5)) - model.generalized_forces(stage, np.zeros(5), f0)
    assert np.abs(r).max() < 1e-12
    # f0 sums to zero (no net translation force), so it adds no load stiffness
    assert abs(f0.sum()) < 1e-12
    eff = gravity_preload_effect(stage)
    assert np.abs(eff["dK"]).max() < 1e-6


def test_stiction_matrices_from_vector_and_complex_step(stage):
    base = stage.param_vector()
    theta = np.array([getattr(stage, n) for n in IDENT_PARAM_NAMES])
    M, D, K, W = stiction_matrices(theta, base)
    lm = linear_model(stage, "stiction")
    np.testing.assert_allclose(K, lm.K)
    np.testing.assert_allclose(M, lm.M)
    # complex step on k1: dK/dk1 = diag(1, 1, 0)
    h = 1e-30
    th = theta.astype(complex)
    th[IDENT_PARAM_NAMES.index("k1")] += 1j * h
    _, _, Kc, _ = stiction_matrices(th, base)
    np.testing.assert_allclose(Kc.imag / h, np.diag([1.0, 1.0, 0.0]), atol=1e-12)


def test_modes_table(stage):
    res = modes(stage)
    for regime in ("stiction", "sliding", "full"):
        f = res[regime].frequencies_hz
        assert np.all(np.diff(f) >= 0)
    st = res["stiction"]
    assert st.is_stable()  # d1 < 0, yet the stiction model is stable through the coupling
    assert np.all(st.damping_ratio > 0)
    assert set(st.names) == {"translation", "yaw", "pitch"}
    # modal normalisation of Eq. (27)
    lm = linear_model(stage, "stiction")
    np.testing.assert_allclose(st.shapes.T @ lm.M @ st.shapes, np.eye(3), atol=1e-12)
    Kd = st.shapes.T @ lm.K @ st.shapes
    np.testing.assert_allclose(Kd, np.diag(np.diag(Kd)), atol=1e-9 * np.abs(Kd).max())
    # sliding: free translation (0 Hz), full: free carts unstable through the negative d1
    assert res["sliding"].frequencies_hz[0] == 0.0
    full = res["full"]
    assert full.frequencies_hz[0] == 0.0
    assert not full.is_stable()
    assert np.nanmin(full.damping_ratio) < 0


def test_statespace_interop(stage):
    control = pytest.importorskip("control")
    lm = linear_model(stage, "stiction")
    sys = lm.to_statespace()
    assert list(sys.input_labels) == ["F_a", "F_b", "F_c"]
    assert list(sys.output_labels) == ["y1", "y2", "theta"]
    # DC gain = K^-1 W_r, with K and W_r from the entries derived independently (docs/errata.md)
    s = stage
    e2, gx = 2 * s.k2 / s.B**2, s.m_p * s.x_g * s.g / s.B
    K = np.array([[s.k1 + e2, -e2, gx], [-e2, s.k1 + e2, -gx], [gx, -gx, 2 * s.k3 - s.m_p * s.g * s.z_g]])
    W = np.array([[(s.B + s.a) / (2 * s.B), 0.5, (s.B - s.a) / (2 * s.B)],
                  [(s.B - s.a) / (2 * s.B), 0.5, (s.B + s.a) / (2 * s.B)], [-s.c, -(s.b + s.c), -s.c]])
    np.testing.assert_allclose(sys.dcgain(), np.linalg.solve(K, W), rtol=1e-9)
    # a unit F_b step ends at K^-1 W_r e_b (python-control's own simulation)
    t = np.linspace(0, 20.0, 20001)
    resp = control.step_response(sys, t, input=1)
    np.testing.assert_allclose(np.asarray(resp.outputs)[..., -1].ravel(), np.linalg.solve(K, W)[:, 1], rtol=1e-4)
    sl = linear_model(stage, "sliding").to_statespace()
    assert list(sl.input_labels) == ["F_a", "F_b", "F_c"] and list(sl.output_labels) == ["y1", "y2", "theta"]


@pytest.mark.parametrize("regime", ["stiction", "sliding", "full"])
def test_statespace_poles_equal_modal_table(stage, regime):
    """python-control's poles and damp() against the modal table of the same model."""
    control = pytest.importorskip("control")
    lm = linear_model(stage, regime)
    r = modes(stage)[regime]
    sys = lm.to_statespace()
    poles = np.sort_complex(control.poles(sys))
    np.testing.assert_allclose(poles, np.sort_complex(r.eigenvalues), rtol=1e-9, atol=1e-5)
    wn, zeta, _ = control.damp(sys, doprint=False)
    keep = wn > 1e-3  # rigid-body poles at round-off level
    got = sorted(set(np.round(wn[keep] / (2 * np.pi), 9)))
    want = r.pole_frequencies_hz[r.pole_frequencies_hz > 0]
    np.testing.assert_allclose(got, want, rtol=1e-7)
    # undamped (D = 0): the poles are exactly +-j 2 pi f of the table (Eq. (26))
    und = dataclasses.replace(lm, D=np.zeros_like(lm.D)).to_statespace()
    w_und = np.sort(np.abs(control.poles(und).imag))[::2]
    np.testing.assert_allclose(w_und / (2 * np.pi), r.frequencies_hz, rtol=1e-9, atol=1e-6)
    # damped: close to the table where the damping is light (first-order modal perturbation)
    if regime == "stiction":
        np.testing.assert_allclose(r.pole_frequencies_hz, r.frequencies_hz, rtol=1e-3)
        np.testing.assert_allclose(r.pole_damping_ratio, r.damping_ratio, rtol=5e-3)


@settings(max_examples=15, deadline=None)
@given(st_.lists(st_.floats(0.7, 1.3), min_size=12, max_size=12), st_.sampled_from([-1.0, 1.0]),
       st_.sampled_from([-1.0, 1.0]))
def test_linearisation_holds_for_other_parameters(scales, sx, sy):
    """FD linearisation equals the symbolic models for perturbed parameter sets, not only Table 1."""
    s = load("pechgraber2025")
    names = ("m_p", "J_xx", "J_zz", "J_yy", "k1", "k2", "k3", "d2", "d3", "z_g", "a", "c")
    changes = {n: getattr(s, n) * f for n, f in zip(names, scales)}
    changes.update(x_g=sx * abs(s.x_g) * scales[0], y_g=sy * abs(s.y_g) * scales[1])
    err = linearisation_check(s.replace(**changes))
    assert max(err.values()) < 1e-6


def test_interferometer_readings_linearise_to_matrix(stage):
    q = np.array([2e-6, 0.0, -1e-6, 0.0, 3e-6])
    lin = stage.interferometer_matrix() @ q[[0, 2, 4]]
    np.testing.assert_allclose(model.interferometer_readings(stage, q), lin, rtol=1e-4, atol=1e-15)
    # beam 3 sits H_ifm above beam 1: theta = (s1 - s3)/H_ifm to first order
    s1, _, s3 = lin
    assert (s1 - s3) / stage.H_ifm == pytest.approx(q[4], rel=1e-12)


def test_presliding_tends_to_stiction(stage):
    """Carts on stiffer and stiffer LuGre bristles approach the carts-fixed stiction model."""
    f_st = modes(stage, regimes=("stiction",))["stiction"].frequencies_hz
    errs = []
    for sigma0 in (1e6, 1e8, 1e10):
        s = stage.replace(friction=dataclasses.replace(stage.friction, sigma0=sigma0))
        r = modal_analysis(linear_model(s, "presliding"), B=s.B)
        assert r.stability == "stable"
        errs.append(np.max(np.abs(r.frequencies_hz[:3] - f_st) / f_st))
    assert errs[0] < 0.03 and errs[1] < errs[0] and errs[2] < 1e-4


def test_negative_stiffness_mode_is_not_reported_as_rigid_body(stage):
    """2 k3 < m_p g z_g: gravity beats the pitch flexure; the divergent mode gets a negative frequency, not 0 Hz."""
    import scipy.linalg

    s = stage.replace(k3=1.0)
    assert 2 * s.k3 < s.m_p * s.g * s.z_g
    res = modes(s)
    for regime, r in res.items():
        assert r.negative_stiffness == ("pitch",), regime
        assert r.stability == "unstable", regime
        i = r.names.index("pitch")
        lm = linear_model(s, regime)
        lam = scipy.linalg.eigh(lm.K, lm.M, eigvals_only=True).min()
        assert lam < 0
        assert r.frequencies_hz[i] == pytest.approx(-np.sqrt(-lam) / (2 * np.pi), rel=1e-9)
        assert np.isnan(r.damping_ratio[i])
        assert np.all(np.diff(r.frequencies_hz) >= 0)
    # the stage's warnings are computed from the values, not copied from Table 1
    assert any("no restoring stiffness" in w for w in s.warnings)
    assert any("UNSTABLE" in w for w in s.warnings)
    assert not any("UNSTABLE" in w or "restoring" in w for w in stage.warnings)
    assert modes(stage)["stiction"].negative_stiffness == ()


def test_kernels_numba_cache_dropped_when_the_generated_model_changes(tmp_path, monkeypatch,
                                                                      kernel_cache_kept_while_unchanged):
    """accelerations/rk4_step (cached by numba on kernels.py only) lose their cache when _generated.py changes."""
    kernels = pytest.importorskip("stagelab.dualstage.model.kernels")

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    (tmp_path / "_generated.py").write_text("v1")
    cached = kernel_cache_kept_while_unchanged(kernels._drop_stale_cache, tmp_path, "kernels.accelerations-150.py311.nbi",
                                               "_generated.mass_matrix-20.py311.nbi")
    (tmp_path / "_generated.py").write_text("v2")  # regenerated model
    assert kernels._drop_stale_cache(tmp_path) and not cached.exists()
    alt = tmp_path / "numba_cache" / "stagelab_dualstage"
    alt.mkdir(parents=True)
    (alt / "kernels.rk4_step-200.py311.1.nbc").write_text("x")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba_cache"))
    (tmp_path / "_generated.py").write_text("v3")
    assert kernels._drop_stale_cache(tmp_path) and not any(alt.iterdir())
