"""Friction: [Pechgraber2025] Eq. (22) and the dynamic LuGre model whose steady state it is."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stagelab.errors import StageConfigError
from stagelab.physics.friction import (
    LuGre,
    coulomb,
    lugre_dzdt,
    lugre_force,
    lugre_static,
    lugre_static_array,
    lugre_z_step,
    sliding_velocity,
)

P = LuGre(r_c=2.0, r_s=2.5, r_v=30.0, v0=2e-3, sigma0=1e6, sigma1=300.0)


def test_pechgraber2025_eq22_values():
    # at v -> 0+ the force is r_s, far from v0 it is r_c + r_v v
    assert lugre_static(1e-12, 2.0, 2.5, 30.0, 2e-3) == pytest.approx(2.5)
    assert lugre_static(-1e-12, 2.0, 2.5, 30.0, 2e-3) == pytest.approx(-2.5)
    assert lugre_static(0.1, 2.0, 2.5, 30.0, 2e-3) == pytest.approx(2.0 + 3.0)
    v = 2e-3
    assert lugre_static(v, 2.0, 2.5, 30.0, 2e-3) == pytest.approx(2.0 + 30 * v + 0.5 * math.exp(-1))
    assert lugre_static(0.0, 2.0, 2.5, 30.0, 2e-3) == 0.0


def test_static_is_odd_and_vectorised():
    v = np.linspace(-0.05, 0.05, 101)
    F = lugre_static_array(v, 2.0, 2.5, 30.0, 2e-3)
    np.testing.assert_allclose(F, -F[::-1], atol=1e-15)
    np.testing.assert_allclose(F, [lugre_static(x, 2.0, 2.5, 30.0, 2e-3) for x in v], rtol=1e-14)
    np.testing.assert_allclose(P.static(v), F)


def test_coulomb():
    assert coulomb(0.3, 2.0, 1.0) == pytest.approx(2.3)
    assert coulomb(-0.3, 2.0) == -2.0
    assert coulomb(0.0, 2.0) == 0.0


@settings(max_examples=50, deadline=None)
@given(st.floats(1e-6, 0.5) | st.floats(-0.5, -1e-6))
def test_dynamic_lugre_steady_state_is_eq22(v):
    z = P.steady_z(v)
    assert lugre_dzdt(z, v, P.r_c, P.r_s, P.v0, P.sigma0) == pytest.approx(0.0, abs=1e-12 * abs(v) + 1e-18)
    assert lugre_force(z, v, *P.to_array()[[0, 1, 2, 3, 4, 5]]) == pytest.approx(P.static(v), rel=1e-12)


def test_z_step_exact_against_fine_integration():
    from scipy.integrate import solve_ivp

    v, h = 5e-3, 2e-4
    ref = solve_ivp(lambda t, z: [lugre_dzdt(z[0], v, P.r_c, P.r_s, P.v0, P.sigma0)], (0, h), [0.0],
                    rtol=1e-12, atol=1e-18).y[0, -1]
    assert lugre_z_step(0.0, v, h, P.r_c, P.r_s, P.v0, P.sigma0) == pytest.approx(ref, rel=1e-8)
    # long steps converge to the steady state (unconditionally stable)
    assert lugre_z_step(0.0, v, 1.0, P.r_c, P.r_s, P.v0, P.sigma0) == pytest.approx(P.steady_z(v), rel=1e-12)
    assert lugre_z_step(1e-6, 0.0, 1.0, P.r_c, P.r_s, P.v0, P.sigma0) == 1e-6


def _mass_on_lugre(force, m=0.5, t_end=1.0, ramp=0.0):
    """A mass pushed by a constant force (ramped up over ``ramp`` s) against dynamic LuGre friction."""
    from scipy.integrate import solve_ivp

    def f(t, x):
        xp, v, z = x
        dz = lugre_dzdt(z, v, P.r_c, P.r_s, P.v0, P.sigma0)
        F = P.sigma0 * z + P.sigma1 * dz + P.r_v * v
        u = force * min(t / ramp, 1.0) if ramp > 0 else force
        return [v, (u - F) / m, dz]

    return solve_ivp(f, (0, t_end), [0.0, 0.0, 0.0], method="LSODA", rtol=1e-9, atol=[1e-12, 1e-12, 1e-15],
                     max_step=1e-3)


def test_stiction_regime_below_rs():
    # force raised slowly to 0.9 r_s: only pre-sliding, x = -(r_s/sigma0) ln(1 - F/r_s) (LuGre, v > 0)
    F = 0.9 * P.r_s
    sol = _mass_on_lugre(F, ramp=0.2, t_end=0.6)
    presliding = -(P.r_s / P.sigma0) * math.log(1 - F / P.r_s)
    assert sol.y[0, -1] == pytest.approx(presliding, rel=0.1)  # creep at v << v0 adds a few per cent
    assert abs(sol.y[1, -1]) < 1e-6


def test_stiction_regime_step_below_rc():
    sol = _mass_on_lugre(0.7 * P.r_c, t_end=0.3)
    assert abs(sol.y[0, -1]) < 5 * 0.7 * P.r_c / P.sigma0
    assert abs(sol.y[1, -1]) < 1e-6


def test_stribeck_hysteresis_step_between_rc_and_rs():
    # a sudden force between r_c and r_s breaks the bristles loose and the body keeps sliding:
    # the Stribeck drop of Eq. (22) makes sticking and sliding both possible there
    F = 0.9 * P.r_s
    sol = _mass_on_lugre(F, t_end=0.5)
    assert sol.y[1, -1] == pytest.approx(sliding_velocity(F, P.r_c, P.r_s, P.r_v, P.v0, from_rest=False), rel=1e-3)


def test_sliding_regime_above_rs():
    F = 1.5 * P.r_s
    sol = _mass_on_lugre(F, t_end=0.3)
    v_ss = sliding_velocity(F, P.r_c, P.r_s, P.r_v, P.v0)
    assert v_ss > 0
    assert sol.y[1, -1] == pytest.approx(v_ss, rel=1e-3)
    assert P.static(v_ss) == pytest.approx(F, rel=1e-10)


def test_sliding_velocity_sticks_below_rs():
    assert sliding_velocity(2.4, P.r_c, P.r_s, P.r_v, P.v0) == 0.0
    assert sliding_velocity(-4.0, P.r_c, P.r_s, P.r_v, P.v0) < 0
    v = sliding_velocity(2.2, P.r_c, P.r_s, P.r_v, P.v0, from_rest=False)
    assert v > 0 and P.static(v) == pytest.approx(2.2, rel=1e-10)
    assert sliding_velocity(1.9, P.r_c, P.r_s, P.r_v, P.v0, from_rest=False) == 0.0
    with pytest.raises(ValueError):
        sliding_velocity(3.0, P.r_c, P.r_s, 0.0, P.v0)


@pytest.mark.parametrize("kwargs, key", [
    (dict(r_c=-1.0), "friction.r_c"),
    (dict(r_s=1.0), "friction.r_s"),
    (dict(r_c=0.0, r_s=0.0), "friction.r_c"),
    (dict(r_c=0.0), "friction.r_c"),
    (dict(r_v=-1.0), "friction.r_v"),
    (dict(v0=0.0), "friction.v0"),
    (dict(sigma0=0.0), "friction.sigma0"),
])
def test_bad_parameters(kwargs, key):
    base = dict(r_c=2.0, r_s=2.5, r_v=30.0, v0=2e-3)
    base.update(kwargs)
    with pytest.raises(StageConfigError) as exc:
        LuGre(**base)
    assert exc.value.key == key


def test_kernels_compile_with_numba():
    numba = pytest.importorskip("numba")
    f = numba.njit(lugre_force)
    assert f(1e-6, 0.01, 2.0, 2.5, 30.0, 2e-3, 1e6, 300.0) == pytest.approx(
        lugre_force(1e-6, 0.01, 2.0, 2.5, 30.0, 2e-3, 1e6, 300.0))
    g = numba.njit(lugre_static)
    assert g(0.01, 2.0, 2.5, 30.0, 2e-3) == pytest.approx(lugre_static(0.01, 2.0, 2.5, 30.0, 2e-3))


# velocities across the Stribeck region (v0 = 2 mm/s) and far beyond, both signs, plus v = 0
_V_GRID = np.concatenate([[0.0], *[s * np.array([1e-9, 1e-6, 1e-4, 5e-4, 1e-3, 1.5e-3, 2e-3, 2.5e-3, 3e-3, 4e-3,
                                                  6e-3, 1e-2, 3e-2, 0.1, 0.5, 2.0]) for s in (1.0, -1.0)]])


@pytest.mark.parametrize("params", [P, LuGre(r_c=0.5, r_s=3.0, r_v=0.0, v0=1e-4, sigma0=1e8, sigma1=10.0),
                                    LuGre(r_c=2.0, r_s=2.0, r_v=100.0, v0=5e-2, sigma0=1e5, sigma1=0.0)],
                         ids=["stage", "stiff-strong-stribeck", "no-stribeck"])
def test_dynamic_lugre_steady_state_is_eq22_on_a_grid(params):
    """Fixed point of the bristle equation on a deterministic grid: F = Eq. (22) to round-off for every v."""
    p = params
    for v in _V_GRID:
        z = p.steady_z(v)
        assert p.dzdt(z, v) == pytest.approx(0.0, abs=1e-13 * max(abs(v), 1e-300)), v
        assert p.force(z, v) == pytest.approx(p.static(v), rel=1e-13, abs=1e-15), v
    # and the bristle dynamics reach it: z relaxes from rest (exact step) to the fixed point
    for v in _V_GRID[_V_GRID != 0]:
        z = 0.0
        for _ in range(200):
            z = lugre_z_step(z, v, 1e-3, p.r_c, p.r_s, p.v0, p.sigma0)
        if abs(v) * p.sigma0 / p.r_s * 0.2 > 50:  # relaxed: 0.2 s is > 50 time constants
            assert p.force(z, v) == pytest.approx(p.static(v), rel=1e-10), v


_DRAG = []


def _drag_rk4_factory():
    if _DRAG:  # compile once per session
        return _DRAG[0]
    numba = pytest.importorskip("numba")
    kernels = pytest.importorskip("stagelab.dualstage.model.kernels")
    dzdt, force = kernels.lugre_dzdt, kernels.lugre_force

    @numba.njit(cache=False)
    def drag(V, x_anchor0, k, m, h, n, r_c, r_s, r_v, v0, s0, s1):
        """Cart of mass m on a spring k whose end moves at V, on dynamic LuGre, classical RK4 at step h."""
        x = 0.0
        v = 0.0
        z = 0.0
        vmax = 0.0
        for i in range(n):
            t = i * h
            st = np.array([x, v, z])
            ks = np.empty((4, 3))
            for stage_ in range(4):
                c = 0.0 if stage_ == 0 else (0.5 if stage_ < 3 else 1.0)
                tt = t + c * h
                xs = st + (c * h) * (ks[stage_ - 1] if stage_ > 0 else np.zeros(3))
                Fr = force(xs[2], xs[1], r_c, r_s, r_v, v0, s0, s1)
                ks[stage_, 0] = xs[1]
                ks[stage_, 1] = (k * (x_anchor0 + V * tt - xs[0]) - Fr) / m
                ks[stage_, 2] = dzdt(xs[2], xs[1], r_c, r_s, v0, s0)
            st = st + h / 6.0 * (ks[0] + 2.0 * ks[1] + 2.0 * ks[2] + ks[3])
            x, v, z = st[0], st[1], st[2]
            if not np.isfinite(v) or abs(v) > 1e3:
                return x, v, z, np.inf
            vmax = max(vmax, abs(v))
        return x, v, z, vmax

    _DRAG.append(drag)
    return drag


def _simulator_nsub(sigma0, v_max, r_c, fs=1e4):
    """Substeps per 10 kHz sample as the dual-stage simulator chooses them (bristle rate sigma0 |v| / r_c)."""
    return int(max(1, math.ceil(sigma0 * max(v_max, 1e-3) / r_c / fs)))


@pytest.mark.parametrize("sigma0", [1e6, 1e7, 1e8])
@pytest.mark.parametrize("V", [0.0, 0.02, 0.1])
def test_stiff_bristles_stable_at_the_simulator_step(sigma0, V):
    """A cart (0.22 kg) dragged through the flexure k1 at V, RK4 at 10 kHz with the simulator's substeps.

    Stable for stiff bristles, and in steady sliding the spring carries exactly Eq. (22); held below r_s
    (V = 0) the cart sticks with a pre-sliding deflection.
    """
    drag = _drag_rk4_factory()
    p = dataclasses_replace(P, sigma0=sigma0)
    m, k = 0.22, 47200.0
    h = 1e-4 / _simulator_nsub(sigma0, V, p.r_c)
    t_end = 0.4
    hold = 0.9 * p.r_s if V == 0 else 0.0
    x, v, z, vmax = drag(V, hold / k, k, m, h, int(round(t_end / h)), p.r_c, p.r_s, p.r_v, p.v0, p.sigma0, p.sigma1)
    assert np.isfinite(vmax)
    if V == 0:
        assert abs(v) < 1e-6
        assert vmax < 1e-2
        spring = k * (hold / k - x)
        assert p.force(z, v) == pytest.approx(spring, rel=1e-6)  # the bristles carry the spring force
        assert abs(spring) < p.r_s
    else:
        assert vmax < 3 * V
        assert v == pytest.approx(V, rel=1e-6)
        spring = k * (V * t_end - x)
        assert spring == pytest.approx(p.static(V), rel=1e-6)


def test_stiff_bristles_need_the_substeps():
    """Without the substeps (one RK4 step per 10 kHz sample) the same stiff case diverges: the test above can fail."""
    drag = _drag_rk4_factory()
    p = dataclasses_replace(P, sigma0=1e7)
    *_, vmax = drag(0.1, 0.0, 47200.0, 0.22, 1e-4, 4000, p.r_c, p.r_s, p.r_v, p.v0, p.sigma0, p.sigma1)
    assert not np.isfinite(vmax)


def dataclasses_replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


@pytest.mark.parametrize("r_v", [30.0, 150.0, 1000.0])
def test_sliding_velocity_is_the_right_root_of_eq22(r_v):
    """Against a dense grid of Eq. (22): from rest the first up-crossing, already sliding the last one, else 0.

    Covers forces between r_c and the local minimum of F_r (no fast sliding state: the old
    root search failed there) and the slow branch below the local maximum.
    """
    r_c, r_s, v0 = 2.0, 2.5, 2e-3
    v = np.concatenate([[0.0], np.geomspace(1e-12, 1.0, 200001)])
    F = lugre_static_array(v, r_c, r_s, r_v, v0)
    for f in np.linspace(r_c * 1.0001, r_s * 1.6, 120):
        up = np.where((F[:-1] < f) & (F[1:] >= f))[0]
        up = up[v[up] > 0]
        for from_rest in (True, False):
            got = sliding_velocity(f, r_c, r_s, r_v, v0, from_rest=from_rest)
            if from_rest:
                want = 0.0 if f <= r_s else v[up[0]]
            else:
                want = v[up[-1]] if len(up) else 0.0
            assert got == pytest.approx(want, rel=2e-4, abs=1e-12), (f, from_rest)
            if got:
                assert lugre_static(got, r_c, r_s, r_v, v0) == pytest.approx(f, rel=1e-12)
                assert sliding_velocity(-f, r_c, r_s, r_v, v0, from_rest=from_rest) == -got
