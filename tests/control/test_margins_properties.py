"""Properties of the margins: independent of the grid, consistent with the closed loop and the Nyquist count."""

import math

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stagelab.control import loop_margins, nyquist_count

SETTINGS = settings(max_examples=20, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
corner = st.floats(min_value=0.05, max_value=50.0)
gain = st.floats(min_value=0.2, max_value=200.0)


def _loop(K, a, b, c, integrator):
    """K / ((s/a + 1)(s/b + 1)(s/c + 1)) [/ s] as a python-control system and as a callable."""
    den = np.polymul(np.polymul([1 / a, 1], [1 / b, 1]), [1 / c, 1])
    if integrator:
        den = np.polymul(den, [1, 0])
    G = ct.tf([K], den)
    return G, lambda f: K / np.polyval(den, 2j * np.pi * np.asarray(f))


def _assert_agree(a, b, deg: float, rel: float) -> None:
    """All crossings and margins of ``a`` and ``b`` agree: frequencies and modulus to ``rel``, degrees/dB to ``deg``."""
    assert a.crossovers_hz == pytest.approx(b.crossovers_hz, rel=rel)
    assert a.phase_margins_deg == pytest.approx(b.phase_margins_deg, abs=deg)
    assert a.gain_margins_db == pytest.approx(b.gain_margins_db, abs=deg)
    assert a.modulus_margin == pytest.approx(b.modulus_margin, rel=rel)


def _cl_unstable(G, g=1.0) -> int:
    return int(np.sum(ct.feedback(g * G, 1).poles().real > 0))


@SETTINGS
@given(K=gain, a=corner, b=corner, c=corner, integrator=st.booleans())
def test_margins_do_not_depend_on_the_grid_density(K, a, b, c, integrator):
    _, L = _loop(K, a, b, c, integrator)
    _assert_agree(loop_margins(L, n=3000), loop_margins(L, n=30000), deg=1e-7, rel=1e-9)


@SETTINGS
@given(K=gain, a=corner, b=corner, c=corner, integrator=st.booleans())
def test_system_callable_and_dense_data_agree(K, a, b, c, integrator):
    G, L = _loop(K, a, b, c, integrator)
    m = loop_margins(G)
    _assert_agree(m, loop_margins(L), deg=1e-7, rel=1e-7)
    f = np.geomspace(m.f_range_hz[0], m.f_range_hz[1], 3000)
    _assert_agree(loop_margins((f, L(f))), m, deg=1e-3, rel=1e-4)


@SETTINGS
@given(K=gain, a=corner, b=corner, c=corner, integrator=st.booleans())
def test_gain_margin_is_where_the_closed_loop_turns_unstable(K, a, b, c, integrator):
    G, _ = _loop(K, a, b, c, integrator)
    m = loop_margins(G)
    assert len(m.gain_margins_db) == 1  # the phase falls monotonically through -180 deg once
    g = 10 ** (m.gain_margin_db / 20)
    assert _cl_unstable(G, g * (1 - 1e-6)) == 0
    assert _cl_unstable(G, g * (1 + 1e-6)) > 0
    # a positive phase margin and gain margin go with a stable loop, and vice versa
    assert (m.gain_margin_db > 0) == (_cl_unstable(G) == 0) == (m.phase_margin_deg > 0 or
                                                                 not m.phase_margins_deg)


@SETTINGS
@given(K=gain, a=corner, b=corner, c=corner, integrator=st.booleans())
def test_nyquist_count_equals_the_closed_loop_unstable_poles(K, a, b, c, integrator):
    G, L = _loop(K, a, b, c, integrator)
    n = nyquist_count(G)
    assert n.encirclements == _cl_unstable(G)
    assert n.integrators == int(integrator)
    assert nyquist_count(L).encirclements == n.encirclements


@SETTINGS
@given(K=st.floats(min_value=0.05, max_value=20.0), a=corner, b=corner)
def test_negative_dc_gain_margin_bounds_the_stable_gains(K, a, b):
    G = ct.tf([-K], np.polymul([1 / a, 1], [1 / b, 1]))
    m = loop_margins(G)
    assert m.phase_crossovers_hz[0] == 0.0
    g0 = 10 ** (-m.gain_margins_db[0] / 20)  # |L(0)|
    assert g0 == pytest.approx(K, rel=1e-12)
    # 1 + g L(0) > 0 exactly for g < 1/K: the crossing at f = 0 is where the real pole crosses
    assert _cl_unstable(G, (1 - 1e-6) / K) == 0 and _cl_unstable(G, (1 + 1e-6) / K) == 1
    assert math.isfinite(m.modulus_margin)


def test_phase_crossover_below_the_default_callable_grid_is_found():
    """A slow pole puts the phase crossover near 0.09 Hz, below a callable's 0.1 Hz start; |L| is monotone there."""
    K, a, b, c = 67.32685861711569, 0.05479722597178424, 10.672343209294175, 14.520283969818525
    G, L = _loop(K, a, b, c, True)
    m = loop_margins(G)
    assert m.gain_margins_db == pytest.approx((-20.745082072235,), abs=1e-7)
    _assert_agree(loop_margins(L), m, deg=1e-7, rel=1e-7)
