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
