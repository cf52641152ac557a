"""Margins where the loop's values are rounded: poles and zeros at the ends of the axis, noise crossings, clusters."""

import math

import control as ct
import numpy as np
import pytest

from stagelab.control import loop_margins
from stagelab.control.loopdata import root_features

DT = 0.01
# 40 / (s (s + 6)) sampled with a zero-order hold: a pole at z = 1, L(z = 1) is infinite
SAMPLED_INTEGRATOR = ct.c2d(ct.tf([40.0], [1.0, 6.0, 0.0]), DT, "zoh")


def _factored(G, dt):
    """``f_hz -> L`` of a discrete transfer function from its roots (the integrator's pole rounded off z = 1)."""
    num, den = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
    z, p, k = np.roots(num), np.roots(den), num[0] / den[0]

    def L(f):
        x = np.exp(2j * np.pi * np.asarray(f, float) * dt)
        return k * np.prod([x - r for r in z], axis=0) / np.prod([x - r for r in p], axis=0)
    return L


@pytest.mark.parametrize("form", ["state space", "callable with fs"])
def test_discrete_integrator_rounded_to_a_finite_dc_value_is_no_phase_crossover_at_zero(form):
    """The state-space and factored forms return L(z = 1) as a large negative number (-3e13), not infinity:
    the grid next to f = 0 does not tend to it, so f = 0 is no phase crossover (the transfer function agrees)."""
    loop = ct.ss(SAMPLED_INTEGRATOR) if form == "state space" else _factored(SAMPLED_INTEGRATOR, DT)
    m = loop_margins(loop, **({} if form == "state space" else {"fs": 1.0 / DT}))
    want = loop_margins(SAMPLED_INTEGRATOR)
    assert 0.0 not in m.phase_crossovers_hz
    assert len(m.phase_crossovers_hz) == len(want.phase_crossovers_hz) == 2
    np.testing.assert_allclose(m.phase_crossovers_hz, want.phase_crossovers_hz, rtol=1e-9)
    np.testing.assert_allclose(m.gain_margins_db, want.gain_margins_db, atol=1e-6)


def test_a_negative_dc_gain_the_grid_tends_to_is_still_a_phase_crossover_at_zero():
    m = loop_margins(ct.ss(ct.c2d(ct.tf([-2.0], [1.0, 1.0]), DT, "zoh")))
    assert m.phase_crossovers_hz[0] == 0.0 and m.gain_margins_db[0] == pytest.approx(-20 * math.log10(2.0))


def test_crossings_and_modulus_minima_are_refined_on_all_brackets_together():
    """0.5 exp(-j 2 pi f tau): a phase crossover and a minimum of |1 + L| every 1/tau Hz, refined on all
    brackets at once (about 100 evaluations of the loop in all, not some 40 per crossing)."""
    tau = 0.05
    calls = []

    def L(f):
        calls.append(np.size(f))
        return 0.5 * np.exp(-2j * np.pi * np.asarray(f) * tau)

    m = loop_margins(L, f_min=1.0, f_max=500.0)
    want = (2 * np.arange(25) + 1) / (2 * tau)
    np.testing.assert_allclose(m.phase_crossovers_hz, want, rtol=1e-10)
    np.testing.assert_allclose(m.gain_margins_db, 20 * math.log10(2.0), atol=1e-10)
    np.testing.assert_allclose(m.modulus_margins_hz, want, rtol=1e-6)
    np.testing.assert_allclose(m.modulus_margins, 0.5, atol=1e-12)
    assert len(calls) < 150


def test_a_cluster_of_roots_around_s_0_rounded_from_a_multiple_integrator_sets_no_frequency():
    f_n, _ = root_features([2e-9, 3e-7j, -3e-7j, -20.0])
    np.testing.assert_allclose(f_n, [20.0 / (2 * math.pi)])
    f_n, _ = root_features([1.0 - 1e-9, 1.0 + 2e-8j, 0.5], dt=1e-3)
    np.testing.assert_allclose(f_n, [abs(math.log(0.5)) / 1e-3 / (2 * math.pi)])


def test_a_tustin_double_zero_at_nyquist_rounded_to_a_tiny_negative_value_is_no_phase_crossover():
    """Tustin's k / s^2 has k dt^2 / 4 (z + 1)^2 / (z - 1)^2: on the negative real axis up to Nyquist, where its
    coefficients (rounded by c2d) leave L(z = -1) = -8e-17 instead of 0, no gain margin of 322 dB."""
    dt = 0.0004217276288080512
    m = loop_margins(ct.c2d(ct.tf([126.8421928780528], [1.0, 0.0, 0.0]), dt, "tustin"))
    assert len(m.phase_crossovers_hz) == len(m.phase_crossover_intervals_hz) == 1
    assert m.phase_crossovers_hz[0] == pytest.approx(m.crossover_hz, rel=1e-9)
    assert all(abs(g) < 1e-6 for g in m.gain_margins_db)


def test_a_zero_at_an_end_of_the_axis_rounded_to_a_negative_value_is_no_phase_crossover():
    f = np.geomspace(0.01, 100.0, 200)
    s = 2j * np.pi * f
    at_dc = loop_margins((np.r_[0.0, f], np.r_[-1e-17, 8 * s**2 / (s + 1) ** 3]))  # a zero at s = 0, rounded
    at_inf = loop_margins(ct.ss([[-1.0, 0.0], [1.0, -1.0]], [[1.0], [0.0]], [[0.0, 4.0]], [[-1e-20]]))
    assert at_dc.phase_crossovers_hz == () and at_inf.phase_crossovers_hz == ()
    assert at_dc.modulus_margin == pytest.approx(loop_margins((f, 8 * s**2 / (s + 1) ** 3)).modulus_margin)


def test_a_small_loop_gain_at_nyquist_is_a_phase_crossover_however_large_the_loop_is_at_the_low_end():
    """0.4 / (z - 1)^3 is -0.05 at z = -1 while |L| reaches 1e24 at the bottom of the grid."""
    loop = lambda f: 0.4 / (np.exp(2j * np.pi * np.asarray(f) * 1e-3) - 1.0) ** 3  # noqa: E731
    m = loop_margins(loop, fs=1e3, f_min=1e-6)
    assert m.phase_crossovers_hz[-1] == pytest.approx(500.0)
    assert m.gain_margins_db[-1] == pytest.approx(-20 * math.log10(0.05), abs=1e-9)


def test_a_multiple_zero_at_nyquist_of_a_state_space_loop_gives_no_phase_crossover_from_its_rounding_floor():
    """Tustin's 40 / (s^2 (s + 2)) as a state-space system: its triple zero at z = -1 is evaluated to ~1e-16 of
    any phase next to Nyquist, which read as phase crossovers of 314 dB at 4380 and 4390 Hz."""
    m = loop_margins(ct.ss(ct.c2d(ct.tf([40.0], [1.0, 2.0, 0.0, 0.0]), 1 / 8780.0, "tustin")))
    assert not any(f > 100.0 for f in m.phase_crossovers_hz)
