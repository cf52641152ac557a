"""Margins from frequency-response data, cross-checked with python-control."""

import math

import control as ct
import numpy as np
import pytest

from stagelab.control import PID, Controller, Notch, loop_margins, to_control
from stagelab.errors import StageConfigError

FS = 10_000.0
PID1 = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)


def _double_integrator(f):
    return 1.0 / (2j * np.pi * np.asarray(f)) ** 2


def _pm_gm_sm(sysdata):
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(sysdata)
    return gm, pm, sm, wpc, wgc, wms


def test_margins_match_python_control_poly_on_low_order_loop():
    c = Controller(PID1, [Notch(245.0, 0.05, 0.25)])
    s = ct.tf("s")
    L = ct.series(ct.tf(to_control(c)), 1 / s**2)
    gm, pm, sm, wpc, wgc, wms = _pm_gm_sm(L)
    m = loop_margins(lambda f: c.frequency_response(f) * _double_integrator(f), f_min=0.1, f_max=5000)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert m.crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-8)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=1e-6)
    assert m.gain_margin_hz == pytest.approx(wpc / (2 * math.pi), rel=1e-8)
    assert m.modulus_margin == pytest.approx(sm, rel=1e-6)


def test_margins_match_python_control_on_frd_data_of_30th_order_loop():
    f0 = [245, 325, 454, 550, 600, 681, 713, 750, 796, 930, 1089, 1245, 1815, 2375]
    D = [0.006, 0.01, 0.1, 0.056, 0.018, 0.032, 0.032, 0.316, 0.1, 0.1, 0.018, 0.032, 0.178, 0.003]
    xi = [0.25, 0.13, 0.05, 0.15, 0.2, 0.1, 0.1, 0.08, 0.08, 0.25, 0.15, 0.15, 0.1, 0.8]
    c = Controller(PID1, [Notch(*a) for a in zip(f0, D, xi)])
    f = np.geomspace(0.1, 5000, 30000)
    L = c.frequency_response(f) * _double_integrator(f)
    frd = ct.frd(L, 2 * np.pi * f)
    gm, pm, sm, wpc, wgc, wms = _pm_gm_sm(frd)
    m = loop_margins((f, L))
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.01)
    assert m.crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-4)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=0.01)
    assert m.modulus_margin == pytest.approx(sm, rel=1e-3)
    # data and callable agree
    mc = loop_margins(lambda f: c.frequency_response(f) * _double_integrator(f))
    assert mc.phase_margin_deg == pytest.approx(m.phase_margin_deg, abs=1e-3)
    assert mc.modulus_margin == pytest.approx(m.modulus_margin, rel=1e-4)
    assert 1 / mc.modulus_margin == pytest.approx(
        np.max(np.abs(1 / (1 + c.frequency_response(f) * _double_integrator(f)))), rel=1e-5)


def test_discrete_margins_match_python_control():
    c = Controller(PID1, [Notch(600.0, 0.1, 0.2)])
    d = c.discretize(FS, delay=True)
    G = ct.c2d(ct.tf([1], [1, 0, 0]), 1 / FS, "zoh")
    L = ct.series(ct.tf(to_control(d)), G)
    # python-control's polynomial method is unreliable for this discrete loop; use its FRD path on its own
    # evaluation of the loop
    w = 2 * np.pi * np.geomspace(0.1, 4999.0, 30000)
    Lw = L(np.exp(1j * w / FS))
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.frd(Lw, w))
    Gf = lambda f: G(np.exp(2j * np.pi * np.asarray(f) / FS))  # noqa: E731
    m = loop_margins(lambda f: d.frequency_response(f) * Gf(f), fs=FS)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.01)
    assert m.crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-4)
    assert m.modulus_margin == pytest.approx(sm, rel=1e-3)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=0.01)


def test_pure_gain_loop_has_no_crossings():
    m = loop_margins(lambda f: 0.5 * np.ones_like(f))
    assert math.isnan(m.crossover_hz) and math.isinf(m.gain_margin_db)
    assert m.modulus_margin == pytest.approx(1.5)
    assert m.summary()["gain_margin_db"] is None


def test_margins_bad_data():
    with pytest.raises(StageConfigError, match="received"):
        loop_margins((np.array([1.0, 2.0]), np.array([1.0])))
    with pytest.raises(StageConfigError, match="received"):
        loop_margins(42)


# ------------------------------------------------------------- every crossing, every input
S = ct.tf("s")


def _s(f):
    return 2j * np.pi * np.asarray(f, dtype=float)


@pytest.mark.parametrize("loop", [-2 / (S + 1), ct.ss(-2 / (S + 1)), lambda f: -2 / (_s(f) + 1)])
def test_negative_dc_gain_gives_a_phase_crossover_at_zero_frequency(loop):
    m = loop_margins(loop)
    assert m.gain_margin_hz == 0.0 and m.phase_crossovers_hz[0] == 0.0
    assert 10 ** (m.gain_margin_db / 20) == pytest.approx(0.5, rel=1e-12)
    # closed loop 1 + g L stable exactly for g < 0.5
    for g, stable in ((0.499, True), (0.501, False)):
        assert bool(np.all(ct.feedback(g * (-2 / (S + 1)), 1).poles().real < 0)) == stable


def test_integrator_loops_have_no_crossover_at_zero_frequency():
    m = loop_margins(lambda f: -1.0 / _s(f) ** 2 * (1 + _s(f) / 3))
    assert 0.0 not in m.phase_crossovers_hz


@pytest.mark.parametrize("make", [lambda G: G, ct.ss, lambda G: ct.frd(G, np.logspace(-2, 2, 500))])
def test_python_control_systems_are_evaluated_on_the_imaginary_axis(make):
    m = loop_margins(make(4 / (S + 1) ** 3))
    assert m.phase_margin_deg == pytest.approx(27.1416, abs=1e-3)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(2.0), abs=1e-3)
    assert m.gain_margin_hz * 2 * math.pi == pytest.approx(math.sqrt(3), rel=1e-4)


def test_crossings_on_exact_samples_are_found():
    f = np.geomspace(0.01, 10, 61)
    L = 4 / (_s(f) / (2 * math.pi) + 1) ** 3  # 4/(s+1)^3 with s in rad/s
    ic = int(np.argmin(np.abs(np.abs(L) - 1)))
    L[ic] = L[ic] / abs(L[ic])  # exactly 0 dB
    ip = int(np.argmin(np.abs(np.angle(-L))))
    L[ip] = complex(-abs(L[ip]), 0.0)  # exactly on the negative real axis
    m = loop_margins((f, L))
    assert f[ic] in m.crossovers_hz and f[ip] in m.phase_crossovers_hz
    # the same rows as magnitude in dB and phase in degrees
    mag_db = np.round(20 * np.log10(np.abs(L)), 12)
    mag_db[ic] = 0.0
    H = 10 ** (mag_db / 20) * np.exp(1j * np.angle(L))
    H[ip] = -abs(H[ip])
    m2 = loop_margins((f, H))
    assert f[ic] in m2.crossovers_hz and f[ip] in m2.phase_crossovers_hz


def test_multiple_crossovers_are_all_listed():
    m = loop_margins(ct.tf(8.75 * np.array([4, 0.4, 1]), np.polymul(np.polymul([100, 1], [1, 0.22, 1]),
                                                                  [0.01, 0.008, 1])))
    assert len(m.crossovers_hz) == 3 and len(m.phase_margins_deg) == 3
    assert len(m.modulus_margins) == 2 and m.modulus_margin == pytest.approx(min(m.modulus_margins))


def test_default_grid_extends_to_a_crossover_below_it():
    G = ct.tf(8.75 * np.array([4, 0.4, 1]), np.polymul(np.polymul([100, 1], [1, 0.22, 1]), [0.01, 0.008, 1]))
    m = loop_margins(lambda f: np.asarray(G(_s(f))).ravel())
    assert m.phase_margin_deg == pytest.approx(97.5941, abs=1e-3)
    assert m.f_range_hz[0] < 0.0135 and any("extended" in n for n in m.notes)


def test_discrete_system_is_analysed_to_its_own_nyquist_frequency():
    G = ct.tf([43.426259364793175], [1.0, 2.5132741228718345, 39.47841760435743]).sample(0.05)
    m = loop_margins(G)
    assert m.f_range_hz[1] == pytest.approx(10.0, rel=1e-8)
    assert m.phase_margin_deg == pytest.approx(18.161, rel=1e-4)
    with pytest.raises(StageConfigError, match="dt"):
        loop_margins(G, fs=100.0)


def test_sampled_callable_without_fs_is_refused():
    G = ct.tf([43.426259364793175], [1.0, 2.5132741228718345, 39.47841760435743]).sample(0.05)
    Lz = lambda f: np.asarray(G(np.exp(2j * np.pi * np.asarray(f) * 0.05))).ravel()  # noqa: E731
    with pytest.raises(StageConfigError, match="fs="):
        loop_margins(Lz)
    assert loop_margins(Lz, fs=20.0).phase_margin_deg == pytest.approx(18.161, rel=1e-4)


def test_phase_crossover_at_nyquist_frequency():
    G = ct.tf([0.5], [1.0, 0.0], 1e-3)  # 0.5 z^-1: -0.5 at z = -1
    for loop, fs in ((G, None), (lambda f: 0.5 * np.exp(-2j * np.pi * np.asarray(f) * 1e-3), 1000.0)):
        m = loop_margins(loop, fs=fs)
        assert m.gain_margin_hz == pytest.approx(500.0) and m.gain_margin_db == pytest.approx(20 * math.log10(2))


def test_modulus_margin_at_an_end_is_flagged():
    m = loop_margins(1 / (S + 1))  # |1 + L| -> 1 from above as w -> inf: no interior minimum
    assert m.modulus_margins == () and "modulus_margin" in m.edge_hits
    assert m.modulus_margin == pytest.approx(1.0) and m.peak_sensitivity_hz == math.inf
    f = np.geomspace(0.01, 1.5, 50) / (2 * math.pi)  # data ending before the minimum at 1.66 rad/s
    G = 1 / (S**3 + 2 * S**2 + 3 * S + 4)
    md = loop_margins((f, np.asarray(G(_s(f))).ravel()))
    assert "modulus_margin" in md.edge_hits and md.peak_sensitivity_hz == pytest.approx(f[-1])
    assert "modulus_margin" not in loop_margins(G).edge_hits


def test_results_say_how_they_were_found():
    f = np.geomspace(0.1, 100, 40)
    m = loop_margins((f, 4 / (_s(f) + 1) ** 3))
    assert m.source == "data" and "log|L|" in m.interpolation and m.n_points == 40
    assert m.f_range_hz == (f[0], f[-1])
    e = loop_margins(4 / (S + 1) ** 3)
    assert e.source == "lti" and e.interpolation == ""
    assert set(e.as_dict()) >= {"modulus_margins", "modulus_margins_hz", "edge_hits", "notes"}


def test_interpolation_is_chosen_for_data_only():
    f = np.geomspace(0.1, 100, 40)
    L = 4 / (_s(f) + 1) ** 3
    reim = loop_margins((f, L), interpolation="re-im")
    assert "Re L" in reim.interpolation and reim.as_dict() != loop_margins((f, L)).as_dict()
    assert loop_margins((f, L), interpolation="log-polar").as_dict() == loop_margins((f, L)).as_dict()
    # a sample at f = 0 gives L(0) and shapes the Re/Im splines as in python-control, without widening the range
    f0 = np.r_[0.0, f]
    m0 = loop_margins((f0, np.r_[4.0, L]), interpolation="re-im")
    assert m0.f_range_hz == (f[0], f[-1])
    with pytest.raises(StageConfigError, match="'log-polar' or 're-im', received 'linear'"):
        loop_margins((f, L), interpolation="linear")
    with pytest.raises(StageConfigError, match="evaluated exactly"):
        loop_margins(4 / (S + 1) ** 3, interpolation="re-im")


def test_short_data_sets_are_accepted():
    f = np.array([0.1, 0.2, 0.3, 0.4, 0.6]) / (2 * math.pi) * 10
    m = loop_margins((f, np.asarray((4 / (S + 1) ** 3)(_s(f))).ravel()))
    assert m.crossover_hz * 2 * math.pi == pytest.approx(1.233, rel=0.05)


def test_frd_interpolation_near_a_lightly_damped_resonance():
    # tsys4 (a zeta = 0.04 mode at 10 rad/s, where the phase crosses -180 and |S| peaks) at 100 points/decade
    G = ct.tf(8.75 * np.array([4, 0.4, 1]), np.polymul(np.polymul([100, 1], [1, 0.22, 1]), [0.01, 0.008, 1]))
    exact = loop_margins(G)
    f = np.geomspace(1e-3, 100, 501)
    m = loop_margins((f, np.asarray(G(_s(f))).ravel()))
    assert m.phase_margin_deg == pytest.approx(exact.phase_margin_deg, abs=1e-6)
    assert m.gain_margin_db == pytest.approx(exact.gain_margin_db, abs=0.05)
    assert m.modulus_margin == pytest.approx(exact.modulus_margin, rel=2e-3)
    assert m.peak_sensitivity_hz == pytest.approx(exact.peak_sensitivity_hz, rel=5e-4)


def test_mimo_loop_at_a_time_breaks_one_loop_with_the_others_closed():
    P = ct.tf([[[4.0], [1.0]], [[0.5], [3.0]]], [[[1, 3, 3, 1], [1, 2, 1]], [[1, 2, 1], [1, 3, 3, 1]]])
    all_m = loop_margins(P)
    assert isinstance(all_m, tuple) and len(all_m) == 2
    # loop 0 with loop 1 closed: l0 = L00 - L01 L10 / (1 + L11)
    Lw = lambda f: np.moveaxis(P(_s(f)), 2, 0) if np.ndim(f) else P(_s(f))  # noqa: E731
    l0 = lambda f: (lambda G: G[:, 0, 0] - G[:, 0, 1] * G[:, 1, 0] / (1 + G[:, 1, 1]))(Lw(np.atleast_1d(f)))  # noqa: E731
    ref = loop_margins(l0)
    assert all_m[0].phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=1e-6)
    assert all_m[0].gain_margin_db == pytest.approx(ref.gain_margin_db, abs=1e-6)
    assert loop_margins(P, channel=0).modulus_margin == pytest.approx(ref.modulus_margin, rel=1e-6)
    # MIMO data and control.FRD, loop at a time
    f = np.geomspace(0.005, 5, 400)
    Hd = np.asarray(P(_s(f)))
    md = loop_margins((f, Hd), channel=0)
    assert md.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=1e-3)
    mf = loop_margins(ct.frd(Hd, 2 * np.pi * f))
    assert mf[1].phase_margin_deg == pytest.approx(all_m[1].phase_margin_deg, abs=1e-3)
    with pytest.raises(StageConfigError, match="channel"):
        loop_margins(P, channel=2)
    # the same loop as a state-space system: 2 x 2 blocks of SISO realisations
    blocks = ct.append(*(ct.ss(P[i, j]) for i in range(2) for j in range(2)))
    Bin, Cout = np.array([[1, 0], [0, 1], [1, 0], [0, 1]]), np.array([[1, 1, 0, 0], [0, 0, 1, 1]])
    Pss = ct.ss(blocks.A, blocks.B @ Bin, Cout @ blocks.C, Cout @ blocks.D @ Bin)
    assert loop_margins(Pss, channel=0).phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=1e-6)


def test_unsupported_loops_raise_stagelab_errors():
    from stagelab.errors import StagelabError

    for bad in ("L", {"f": 1}, (np.ones(3), np.ones(4)), ct.ss(np.zeros((1, 1)), np.ones((1, 2)), np.ones((1, 1)), 0)):
        with pytest.raises(StagelabError, match="received"):
            loop_margins(bad)
    sat = ct.nlsys(lambda t, x, u, params: -x + u, lambda t, x, u, params: x, states=1, inputs=1, outputs=1)
    with pytest.raises(StagelabError, match="NonlinearIOSystem"):
        loop_margins(sat)
    with pytest.raises(StagelabError, match="proper"):
        loop_margins(ct.tf([1, 2, 3], [1, 1]))
    with pytest.raises(StagelabError, match="dt=True"):
        loop_margins(ct.tf([1], [1, 0.5], True))


def test_stagelab_frd_is_read_like_its_arrays():
    from stagelab.linear.frd import FRD

    f = np.geomspace(0.01, 10, 300)
    H = np.asarray((4 / (S + 1) ** 3)(2j * np.pi * f)).ravel()
    m = loop_margins(FRD(f, H))
    assert m.as_dict() == loop_margins((f, H)).as_dict()
    # MIMO data loop at a time; a sampled-data FRD keeps its Nyquist frequency
    G = np.zeros((f.size, 2, 2), complex)
    G[:, 0, 0], G[:, 1, 1] = H, 0.5 * H
    both = loop_margins(FRD(f, G))
    assert both[0].phase_margin_deg == pytest.approx(m.phase_margin_deg, abs=1e-9)
    Gz = ct.tf([0.5], [1.0, 0.0], 1e-3)
    fz = np.linspace(1.0, 500.0, 200)
    md = loop_margins(FRD(fz, np.asarray(Gz(np.exp(2j * np.pi * fz * 1e-3))).ravel(), dt=1e-3))
    assert md.gain_margin_hz == pytest.approx(500.0) and md.gain_margin_db == pytest.approx(20 * math.log10(2))


def test_modulus_minima_of_a_companion_form_realisation_are_not_rounding_noise():
    # ct.ss of this transfer function is a companion form whose response is rounded to ~1e-6 unbalanced:
    # |1 + L| ~ 1.0014 below 1e-4 Hz then showed thousands of noise minima
    G = ct.tf([1.67e8, 9.719e5, 1.596e5, 2137, 37.42], [1, -18.55, 2506, 427, 6.068e4, 2.613e4])
    m = loop_margins(ct.ss(G))
    sm = ct.stability_margins(G, returnall=True)[2]
    assert np.allclose(m.modulus_margins, sm, rtol=1e-7)


def test_a_loop_through_minus_one_has_a_modulus_margin_of_zero():
    m = loop_margins(4 / S**2)  # 1 + L = 0 at w = 2 rad/s
    assert m.modulus_margins[0] < 1e-10
    assert m.modulus_margins_hz[0] * 2 * math.pi == pytest.approx(2.0, rel=1e-10)


@pytest.mark.filterwarnings("ignore:stability_margins. Falling back:UserWarning")
def test_modulus_minima_of_a_discrete_loop_with_poles_crowding_z_1_are_not_rounding_noise():
    # its polynomials cancel to ~1e-6 near z = 1: |1 + L| ~ 7.48 there is flat up to rounding
    dt = 1.365e-3
    G = ct.tf(2.44e-7 * np.poly(np.roots([2.44e-07, 2.455e-07, -2.409e-07, -2.424e-07])),
              np.poly([0.99998256, 0.99943447, 0.90298723]), dt)
    m = loop_margins(G)
    sm, wms = ct.stability_margins(G, returnall=True)[2::3]
    assert len(m.modulus_margins) == 1
    assert m.modulus_margins[0] == pytest.approx(sm[0], rel=1e-8)
    assert 2 * math.pi * m.modulus_margins_hz[0] == pytest.approx(wms[0], rel=1e-3)


def test_a_discrete_integrator_rounded_to_a_finite_negative_dc_gain_is_no_phase_crossover_at_zero():
    den = np.poly([1.0, 0.90825941, -0.99872738, -0.71999311])  # den(1) evaluates to 3e-16, not 0
    m = loop_margins(ct.tf([-1e-3], den, 0.0086))
    assert 0.0 not in m.phase_crossovers_hz
    assert m.gain_margins_db == pytest.approx((70.40821433209257, 2.670697408551839), abs=1e-6)


def test_a_transfer_function_without_correct_digits_is_reported():
    # poles and zeros crowding z = 1 within 1e-3: the polynomials cancel to a rounding error above 100 %
    dt = 0.0022
    z = np.r_[1.0039573 + 0.00245195j, 0.99992595 + 0.0049325j, 0.99600178 + 0.00246385j]
    p = np.r_[0.99957588 + 0.00998661j, 1.00146019 + 0.00091852j]
    G = ct.tf(np.real(np.poly(np.r_[z, z.conj()])), np.real(np.poly(np.r_[p, p.conj(), 0.99890651, 0.975878])), dt)
    with pytest.warns(RuntimeWarning, match="not reliable"):
        m = loop_margins(G)
    assert any("rounding error" in n for n in m.notes)
    assert 0.0 not in m.phase_crossovers_hz


def test_modulus_minima_of_a_state_space_loop_near_clustered_poles_are_not_rounding_noise():
    """A companion-form realisation of a discrete loop with poles crowding z = 1 carries no rounding estimate."""
    s = ct.tf("s")
    Gc = 2e3 * (s / 5 + 1) / ((s ** 2 + 0.0648 * s + 0.1184) * (s / 0.535 + 1) * (s / 74.9 + 1) * (s / 130.1 + 1))
    G = ct.ss(ct.c2d(Gc, 0.006967, "zoh"))
    m = loop_margins(G)
    _, _, sm, _, _, wms = ct.stability_margins(G, returnall=True)
    assert m.modulus_margins == pytest.approx(tuple(sm), rel=1e-6)
    assert m.modulus_margins_hz == pytest.approx(tuple(wms / (2 * math.pi)), rel=1e-4)


def test_modulus_minima_of_a_loop_oscillating_with_a_few_grid_points_per_period_are_all_kept():
    """A 0.1 s delay on 50 points over 1000-1100 Hz (4.6 points per period): the third differences of |1 + L|
    are as large as its minima are deep, as for rounding noise, but a finer grid resolves every one."""
    m = loop_margins(lambda f: 0.5 * np.exp(-0.2j * np.pi * np.asarray(f)), f_min=1000.0, f_max=1100.0, n=50)
    f_min = np.array(m.modulus_margins_hz)
    np.testing.assert_allclose(f_min[f_min >= 1000.0], 1005.0 + 10.0 * np.arange(10), rtol=1e-9)
    np.testing.assert_allclose(m.modulus_margins, 0.5, rtol=1e-12)


@pytest.mark.parametrize("loop, says", [
    ((np.geomspace(1, 10, 5), np.array([1, 2, np.nan, 3, 4], complex)), "1 zero or non-finite value"),
    ((np.array([1.0, np.nan, 3.0]), np.ones(3, complex)), "non-finite frequencies"),
    ((["a", "b"], [1, 2]), "not numeric arrays"),
    (lambda f: 1 / 0, "ZeroDivisionError"),
    (lambda f: np.ones(3), "shape (3,)"),
    (lambda f: np.full(np.shape(f), np.nan + 0j), "finite and non-zero at only 0 grid points"),
])
def test_bad_loops_are_refused_in_one_line_saying_what_was_received(loop, says):
    with pytest.raises(StageConfigError) as exc:
        loop_margins(loop)
    msg = str(exc.value)
    assert says in msg and "received" in msg and "expected" in msg and "\n" not in msg


def test_modulus_margin_of_a_sharp_resonance_is_never_optimistic():
    """A lightly damped resonance has large third differences of |1 + L|; its minimum is still found."""
    s = ct.tf("s")
    zeta, wn, k = 0.013769011124273315, 156.1929631934497, 7.5255524293583
    loop = -k * wn**2 / (s**2 + 2 * zeta * wn * s + wn**2) * 10 / (s + 10) / (s + 1)
    w = 2 * np.pi * np.logspace(-3, 5, 400_000)
    brute = np.min(np.abs(1 + loop(1j * w)))
    assert loop_margins(loop).modulus_margin == pytest.approx(brute, rel=1e-6)
