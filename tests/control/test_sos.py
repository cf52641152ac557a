"""Discretisation, SOS filtering and python-control interop."""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal

from stagelab.control import (PID, Controller, Notch, delay_section, freqresp_continuous, freqresp_discrete,
                              sos_filter, sos_step, sos_step_py, to_control, tustin)
from stagelab.linear.discretize import zoh
from stagelab.errors import ModelError, StageConfigError

FS = 10_000.0


def _table1_like():
    pid = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)
    return Controller(pid, [Notch(245, 0.006, 0.25), Notch(930, 0.1, 0.25), Notch(2375, 0.003, 0.8)])


def test_zoh_equals_python_control_c2d():
    A = np.array([[0.0, 1.0], [-(2 * math.pi * 30) ** 2, -2.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    Ad, Bd = zoh(A, B, 1e-4)
    ref = ct.c2d(ct.ss(A, B, C, 0), 1e-4, "zoh")
    assert np.allclose(Ad, ref.A, rtol=1e-12, atol=1e-15)
    assert np.allclose(Bd, ref.B, rtol=1e-12, atol=1e-18)


def test_zoh_of_double_integrator_closed_form():
    Ad, Bd = zoh([[0, 1], [0, 0]], [[0], [1]], 0.01)
    assert np.allclose(Ad, [[1, 0.01], [0, 1]])
    assert np.allclose(Bd, [[0.5e-4], [0.01]])


def test_plain_tustin_equals_scipy_bilinear():
    row = Notch(300.0, 0.1, 0.2).sos()[0]
    b, a = scipy.signal.bilinear(row[:3], row[3:], fs=FS)
    d = tustin(row[None, :], FS)[0]
    assert np.allclose(d[:3], b / a[0], rtol=1e-12)
    assert np.allclose(d[3:], a / a[0], rtol=1e-12)


def test_delay_section_is_one_sample():
    f = np.array([10.0, 1000.0])
    assert np.allclose(freqresp_discrete(delay_section(), f, FS), np.exp(-2j * np.pi * f / FS))
    c = _table1_like()
    d0, d1 = c.discretize(FS), c.discretize(FS, delay=True)
    assert d1.sos.shape[0] == d0.sos.shape[0] + 1
    assert np.allclose(d1.frequency_response(f), d0.frequency_response(f) * np.exp(-2j * np.pi * f / FS))


def test_sos_step_matches_scipy_sosfilt():
    d = _table1_like().discretize(FS, delay=True)
    rng = np.random.default_rng(1)
    u = rng.standard_normal(2000)
    ref = scipy.signal.sosfilt(np.array(d.sos), u)
    y = sos_filter(d.sos, u)
    assert np.allclose(y, ref, rtol=1e-10, atol=1e-9 * np.abs(ref).max())
    st = d.initial_state()
    y_py = [sos_step_py(d.sos, st, x) for x in u[:50]]
    assert np.allclose(y_py, ref[:50], rtol=1e-12)
    st = np.zeros((d.sos.shape[0], 2))
    y_nb = [sos_step(d.sos, st, x) for x in u[:50]]  # compiled kernel on the read-only array
    assert np.allclose(y_nb, ref[:50], rtol=1e-12)


def test_to_control_continuous_and_discrete():
    c = _table1_like()
    f = np.geomspace(1, 4000, 40)
    w = 2 * np.pi * f
    sys = to_control(c)
    assert isinstance(sys, ct.StateSpace) and sys.nstates == 2 * 4
    assert np.allclose(sys(1j * w).ravel(), c.frequency_response(f), rtol=1e-8)
    dsys = to_control(c, dt=1 / FS, delay=True)
    assert dsys.dt == pytest.approx(1 / FS)
    d = c.discretize(FS, delay=True)
    assert np.allclose(dsys(np.exp(1j * w / FS)).ravel(), d.frequency_response(f), rtol=1e-8)
    tf = to_control(PID(1.0, 2.0, 0.1, 0.01), form="tf")
    assert isinstance(tf, ct.TransferFunction)
    assert np.allclose(tf(1j * w).ravel(), PID(1.0, 2.0, 0.1, 0.01).frequency_response(f), rtol=1e-10)


def test_tustin_bad_inputs():
    with pytest.raises(StageConfigError, match="shape"):
        tustin(np.ones((2, 5)), FS)
    with pytest.raises(StageConfigError, match="sampling frequency"):
        tustin(Notch(10, 0.1, 0.1).sos(), -1.0)


@pytest.mark.parametrize("pid", [PID(2.0, 5.0, 0.0, 0.0), PID(2.0, 0.0, 0.1, 0.01), PID(2.0, 0.0, 0.0, 0.0)])
def test_lower_order_sections_get_no_poles_on_the_unit_circle_at_minus_one(pid):
    # PI, PD and P are first/zeroth-order sections; Tustin must not leave a pole-zero pair at z = -1
    d = Controller(pid).discretize(FS)
    poles = np.roots(np.r_[1.0, d.sos[0, 4:]])
    assert np.all(np.abs(poles + 1.0) > 1e-3), poles
    row = pid.sos()[0]
    b, a = scipy.signal.bilinear(np.trim_zeros(row[:3], "f"), np.trim_zeros(row[3:], "f"), fs=FS)
    f = np.array([1.0, 100.0, 3000.0])
    w = np.exp(-2j * np.pi * f / FS)
    ref = np.polyval(b[::-1], w) / np.polyval(a[::-1], w)
    assert np.allclose(d.frequency_response(f), ref, rtol=1e-12)
    # and a discrete PI closes a stable loop on a stable plant (no marginal pole at Nyquist)
    import control as ct

    G = ct.c2d(ct.tf([1.0], [1.0, 20.0]), 1 / FS, "zoh")
    cl = ct.feedback(ct.series(to_control(d), G), 1)
    assert np.max(np.abs(cl.poles())) < 1.0 - 1e-9


def test_improper_section_is_refused():
    from stagelab.errors import ModelError

    with pytest.raises(ModelError, match="improper"):
        tustin(np.array([[1.0, 0.0, 1.0, 0.0, 1.0, 1.0]]), FS)


def test_tustin_names_the_pole_at_plus_c_it_cannot_map():
    fs = 1000.0
    with pytest.raises(ModelError, match=r"s = \+c = 2000"):
        tustin([[0, 1, 0, 0, 1, -2 * fs]], fs)  # s / (s - 2 fs)
    with pytest.raises(ModelError, match=r"s = \+c"):
        tustin([[1, 0, 0, 1, -2 * fs - 1.0, 2 * fs]], fs)  # pole pair at s = 1 and s = 2 fs


def test_from_control_round_trips_the_pid_notch_controller():
    from stagelab.control import from_control

    c = Controller(PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4),
                   (Notch(245, 0.006, 0.25), Notch(930, 0.1, 0.25), Notch(2375, 0.003, 0.8)))
    for sys in (to_control(c), to_control(c, form="tf")):
        back = from_control(sys, form="controller")
        assert isinstance(back, Controller) and len(back.notches) == 3
        for a, b in zip((back.pid.kp, back.pid.ki, back.pid.kd, back.pid.tf), (5.6e4, 1.76e6, 4.45e2, 4.97e-4)):
            assert a == pytest.approx(b, rel=1e-9)
        for n, m in zip(back.notches, c.notches):
            assert (n.f0, n.depth, n.width) == pytest.approx((m.f0, m.depth, m.width), rel=1e-9)
    f = np.geomspace(0.1, 5000, 300)
    sos = from_control(to_control(c))
    assert np.allclose(freqresp_continuous(sos, f), c.frequency_response(f), rtol=1e-9)
    d = c.discretize(FS, delay=True)
    dd = from_control(to_control(d), form="controller")
    assert dd.fs == FS
    assert np.allclose(dd.frequency_response(f[f < FS / 2]), d.frequency_response(f[f < FS / 2]), rtol=1e-8)
    # PI, plain sections and the errors
    assert from_control(ct.tf([1.0, 2.0], [1.0, 0.0]), form="controller").pid == PID(kp=1.0, ki=2.0, kd=0.0, tf=0.0)
    s = ct.tf("s")
    assert np.allclose(freqresp_continuous(from_control(4 / (s + 1) ** 3), f), 4 / (2j * np.pi * f + 1) ** 3)
    with pytest.raises(ModelError, match="not a PID"):
        from_control(4 / (s + 1) ** 3, form="controller")
    with pytest.raises(ModelError, match="improper"):
        from_control(ct.tf([1, 2, 3], [1, 0]))
    with pytest.raises(StageConfigError, match="received"):
        from_control("C")
