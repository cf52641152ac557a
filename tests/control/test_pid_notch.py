"""PID (Eq. (31)) and notch (Eq. (32)) of [Pechgraber2025], continuous and discrete."""

import math

import numpy as np
import pytest

from stagelab.control import PID, Controller, Notch, freqresp_continuous, freqresp_discrete, tustin
from stagelab.errors import StageConfigError

FS = 10_000.0


def test_notch_unit_gain_far_from_centre_and_depth_at_centre():
    n = Notch(f0=600.0, depth=0.05, width=0.2)
    far = n.frequency_response([0.1, 1e6])
    assert np.allclose(np.abs(far), 1.0, atol=1e-5)
    assert abs(n.frequency_response([600.0])[0]) == pytest.approx(0.05, rel=1e-12)
    assert n.depth_db == pytest.approx(20 * math.log10(0.05))


@pytest.mark.parametrize("depth,width", [(0.0, 0.1), (0.01, 0.25), (0.1, 0.05), (0.3, 0.8)])
def test_notch_band_edges_as_eq32_implies(depth, width):
    n = Notch(f0=450.0, depth=depth, width=width)
    lo, hi = n.band_edges_hz
    assert hi - lo == pytest.approx(2 * width * 450.0, rel=1e-12)
    assert math.sqrt(lo * hi) == pytest.approx(450.0, rel=1e-12)
    level = (1 + depth**2) / 2  # -3 dB for D -> 0
    g2 = np.abs(n.frequency_response([lo, hi])) ** 2
    assert np.allclose(g2, level, rtol=1e-10)
    # inside the band the gain is below the edge level, outside above
    g_in = np.abs(n.frequency_response([lo * 1.01, hi / 1.01])) ** 2
    g_out = np.abs(n.frequency_response([lo / 1.01, hi * 1.01])) ** 2
    assert np.all(g_in < level) and np.all(g_out > level)


def test_notch_zero_depth_is_minus_3db_at_edges():
    n = Notch(f0=1000.0, depth=0.0, width=0.1)
    g = 20 * np.log10(np.abs(n.frequency_response(list(n.band_edges_hz))))
    assert np.allclose(g, -10 * math.log10(2), atol=1e-9)


def test_discrete_prewarped_notch_depth_and_minimum_at_design_frequency():
    n = Notch(f0=2375.0, depth=0.01, width=0.1)
    d = tustin(n.sos(), FS, [n.f0])
    assert abs(freqresp_discrete(d, [n.f0], FS)[0]) == pytest.approx(0.01, rel=1e-9)
    f = np.linspace(2000, 2800, 80001)
    g = np.abs(freqresp_discrete(d, f, FS))
    assert f[np.argmin(g)] == pytest.approx(n.f0, abs=0.02)
    # without pre-warping the minimum moves down (frequency warping of Tustin)
    d0 = tustin(n.sos(), FS)
    f_min0 = f[np.argmin(np.abs(freqresp_discrete(d0, f, FS)))]
    assert f_min0 < n.f0 - 50


def test_discrete_notch_band_edges_and_unit_gain():
    n = Notch(f0=800.0, depth=0.1, width=0.15)
    d = tustin(n.sos(), FS, [n.f0])
    assert abs(freqresp_discrete(d, [0.0], FS)[0]) == pytest.approx(1.0, abs=1e-12)
    assert abs(freqresp_discrete(d, [FS / 2], FS)[0]) == pytest.approx(1.0, abs=1e-12)
    # bilinear map: analogue edge w_a maps to the digital f with tan(pi f/fs) c = w_a
    c = n.w0 / math.tan(math.pi * n.f0 / FS)
    edges = [FS / math.pi * math.atan(2 * math.pi * e / c) for e in n.band_edges_hz]
    g2 = np.abs(freqresp_discrete(d, edges, FS)) ** 2
    assert np.allclose(g2, (1 + 0.1**2) / 2, rtol=1e-9)


def test_pid_integrator_slope_and_derivative_rolloff():
    pid = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)
    f = np.array([1e-3, 1e-2])
    g = np.abs(pid.frequency_response(f))
    slope = np.diff(20 * np.log10(g))[0]  # per decade
    assert slope == pytest.approx(-20.0, abs=0.01)
    assert g[0] == pytest.approx(1.76e6 / (2 * math.pi * 1e-3), rel=1e-5)
    hi = np.abs(pid.frequency_response([1e6]))[0]
    assert hi == pytest.approx(5.6e4 + 4.45e2 / 4.97e-4, rel=1e-4)  # kp + kd/Tt
    # SOS form equals Eq. (31) as written
    f = np.geomspace(0.1, 1e4, 50)
    assert np.allclose(freqresp_continuous(pid.sos(), f), pid.frequency_response(f), rtol=1e-12)


def test_pid_discrete_matches_continuous_well_below_nyquist():
    pid = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)
    d = Controller(pid).discretize(FS)
    f = np.array([1.0, 10.0, 80.0])
    rel = np.abs(d.frequency_response(f) / pid.frequency_response(f) - 1)
    assert np.all(rel < 1e-2)
    # integrator preserved: pole at z = 1
    assert np.allclose(np.roots([1, *d.sos[0, 4:]]).real.max(), 1.0, atol=1e-12)


def test_pid_standard_form_roundtrip():
    pid = PID.from_standard(kp=2.0, ti=0.5, td=0.1, tf=0.01)
    assert (pid.ki, pid.kd) == pytest.approx((4.0, 0.2))
    assert (pid.ti, pid.td) == pytest.approx((0.5, 0.1))
    pi = PID(kp=1.0, ki=0.0, kd=0.0, tf=0.0)
    assert np.allclose(freqresp_continuous(pi.sos(), [1.0, 100.0]), 1.0)


@pytest.mark.parametrize(
    "kwargs,key",
    [
        (dict(kp=-1.0, ki=0.0, kd=0.0, tf=0.0), "pid.kp"),
        (dict(kp=1.0, ki=-2.0, kd=0.0, tf=0.0), "pid.ki"),
        (dict(kp=1.0, ki=0.0, kd=1.0, tf=0.0), "pid.tf"),
        (dict(kp=1.0, ki=0.0, kd=0.0, tf=math.nan), "pid.tf"),
        (dict(kp=0.0, ki=0.0, kd=0.0, tf=0.0), "pid"),
    ],
)
def test_pid_bad_inputs(kwargs, key):
    with pytest.raises(StageConfigError) as e:
        PID(**kwargs)
    assert e.value.key == key
    assert isinstance(e.value, ValueError)
    assert "received" in str(e.value)


@pytest.mark.parametrize("kwargs", [dict(f0=0.0, depth=0.1, width=0.1), dict(f0=10.0, depth=-0.1, width=0.1),
                                    dict(f0=10.0, depth=0.1, width=0.0)])
def test_notch_bad_inputs(kwargs):
    with pytest.raises(StageConfigError, match="received"):
        Notch(**kwargs)


def test_notch_above_nyquist_is_refused():
    c = Controller(PID(1.0, 0.0, 0.0, 0.0), [Notch(6000.0, 0.1, 0.1)])
    with pytest.raises(StageConfigError, match="Nyquist") as e:
        c.discretize(FS)
    assert e.value.key == "controller.notches[0].f0"
    with pytest.raises(StageConfigError, match="Nyquist"):
        tustin(Notch(5000.0, 0.1, 0.1).sos(), FS, [5000.0])


from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=40, deadline=None)
@given(f0=st.floats(10.0, 4000.0), depth=st.floats(0.0, 0.9), width=st.floats(0.01, 1.0))
def test_notch_properties_hold_for_any_parameters(f0, depth, width):
    n = Notch(f0, depth, width)
    lo, hi = n.band_edges_hz
    g = np.abs(n.frequency_response([f0, lo, hi]))
    assert g[0] == pytest.approx(depth, abs=1e-9)
    assert g[1] ** 2 == pytest.approx((1 + depth**2) / 2, rel=1e-9)
    assert g[2] ** 2 == pytest.approx((1 + depth**2) / 2, rel=1e-9)
    # never amplifies
    f = np.geomspace(f0 / 100, f0 * 100, 200)
    assert np.all(np.abs(n.frequency_response(f)) <= 1 + 1e-12)
    # the pre-warped discrete notch keeps its centre gain
    fs = 10_000.0
    if f0 < 0.45 * fs:
        d = tustin(n.sos(), fs, [f0])
        assert abs(freqresp_discrete(d, [f0], fs)[0]) == pytest.approx(depth, abs=1e-9)
