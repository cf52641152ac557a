"""Samples lying exactly on a crossing curve, and loops lying on it over a stretch."""

import math

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stagelab.control import loop_margins
from stagelab.control.loopdata import FrdInterpolant

SETTINGS = settings(max_examples=8, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
F = np.geomspace(0.1, 10.0, 17)
X = np.log(F)


def _polar(logmag, phase):
    return np.exp(np.asarray(logmag) + 1j * np.asarray(phase))


def _interpolant_crossings(f, L):
    """Sign changes of log|L| and arg(-L) (where Re L < 0) of the log-polar interpolant on a dense grid [Hz]."""
    fi = np.geomspace(f[0], f[-1], 400_001)
    H = FrdInterpolant(f, L)(fi)
    g, a = np.log(np.abs(H)), np.angle(-H)
    gc = fi[1:][np.sign(g[:-1]) * np.sign(g[1:]) < 0]
    pc = fi[1:][(np.sign(a[:-1]) * np.sign(a[1:]) < 0) & (np.abs(np.diff(a)) < 1) & (H.real[1:] < 0)]
    return gc, pc


# the samples k, k+1 lie on the curve; the curve of the samples is a polynomial the spline reproduces
CURVES = {
    "two crossings, above between": (lambda x, k: -(x - X[k]) * (x - X[k + 1]), [8, 9]),
    "two crossings, below between": (lambda x, k: (x - X[k]) * (x - X[k + 1]), [8, 9]),
    "three crossings": (lambda x, k: (x - X[k]) * (x - X[k + 1]) * (x - X[k + 2]), [8, 9, 10]),
    "a touch": (lambda x, k: -((x - X[k]) ** 2), [8]),
    "a run at the low end": (lambda x, k: -(x - X[0]) * (x - X[1]), [0, 1]),
    "a run at the high end": (lambda x, k: (x - X[-2]) * (x - X[-1]), [15, 16]),
}


@pytest.mark.parametrize("name", list(CURVES))
def test_neighbouring_samples_exactly_at_0_db_are_told_apart_by_the_interpolant(name):
    curve, on = CURVES[name]
    y = 0.5 * curve(X, 8)
    y[on] = 0.0  # rows at exactly 0.0 dB
    L = _polar(y, -0.75 * math.pi)
    m = loop_margins((F, L))
    assert m.crossovers_hz == pytest.approx(tuple(F[on]), rel=1e-12)
    assert m.phase_margins_deg == pytest.approx((45.0,) * len(on), abs=1e-9)
    gc, _ = _interpolant_crossings(F, L)  # every sign change between the samples is one of them
    assert all(np.min(np.abs(np.log(F[on] / v))) < 1e-4 for v in gc)
    assert ("gain_crossover" in m.edge_hits) == ("end" in name)


@pytest.mark.parametrize("name", list(CURVES))
def test_neighbouring_samples_exactly_on_the_negative_real_axis_are_told_apart(name):
    curve, on = CURVES[name]
    phase = math.pi + 0.3 * curve(X, 8)
    L = _polar(np.log(2.0) - 0.1 * X, phase)
    L[on] = -np.abs(L[on])  # rows with Im L = 0 exactly
    m = loop_margins((F, L))
    assert m.phase_crossovers_hz == pytest.approx(tuple(F[on]), rel=1e-12)
    assert m.gain_margins_db == pytest.approx(tuple(-20 * np.log10(np.abs(L[on]))), abs=1e-9)
    assert ("phase_crossover" in m.edge_hits) == ("end" in name)


def _band_loop(shape):
    """|L| = 1 exactly for 1 <= f <= 2 Hz, phase -135 deg; below / above as ``shape`` says."""
    x0, x1 = 0.0, math.log(2.0)

    def L(f):
        x = np.log(np.asarray(f, dtype=float))
        below, above = np.minimum(x - x0, 0.0), np.maximum(x - x1, 0.0)
        g = below + above if shape == "crossing" else below - above
        return _polar(g, -0.75 * math.pi)
    return L


@pytest.mark.parametrize("shape", ["crossing", "touch"])
def test_a_stretch_at_0_db_is_one_gain_crossover_with_its_interval(shape):
    m = loop_margins(_band_loop(shape))
    assert len(m.crossovers_hz) == 1 and 1.0 <= m.crossovers_hz[0] <= 2.0
    assert m.phase_margins_deg == pytest.approx((45.0,), abs=1e-9)
    (lo, hi), = m.crossover_intervals_hz
    assert lo == pytest.approx(1.0, rel=3e-3) and hi == pytest.approx(2.0, rel=3e-3)  # to the grid spacing


@pytest.mark.parametrize("form", ["tf", "ss", "callable"])
def test_a_loop_on_the_negative_real_axis_is_one_phase_crossover_not_rounding_noise(form):
    dt, k = 1e-3, 100.0
    G = ct.c2d(ct.tf([k], [1, 0, 0]), dt, "tustin")  # k (dt/2)^2 (z + 1)^2 / (z - 1)^2: real, negative
    z = lambda f: np.exp(2j * np.pi * np.asarray(f) * dt)  # noqa: E731
    loop = {"tf": G, "ss": ct.ss(G), "callable": lambda f: k * dt ** 2 / 4 * (z(f) + 1) ** 2 / (z(f) - 1) ** 2}[form]
    with pytest.warns(RuntimeWarning) if form == "tf" else _no_warning():
        m = loop_margins(loop, fs=1 / dt if form == "callable" else None)
    f_c = math.sqrt(k) / (2 * math.pi)  # |L| = 1 near k / w^2 = 1
    assert m.phase_crossovers_hz == pytest.approx((f_c,), rel=1e-5)
    assert m.gain_margins_db == pytest.approx((0.0,), abs=1e-9)  # L = -1 there
    (lo, hi), = m.phase_crossover_intervals_hz
    assert lo <= 0.1 and hi == pytest.approx(500.0, rel=1e-5)
    assert "phase_crossover" in m.edge_hits and any("negative real axis" in n for n in m.notes)


class _no_warning:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_magnitude_approaching_1_at_the_end_of_the_grid_is_no_crossover():
    m = loop_margins(ct.tf([1.0], [1.0, 1.0]))
    assert m.crossovers_hz == () and m.crossover_intervals_hz == ()


# ----------------------------------------------------------------------- properties
def _bump_data(n, peak, below):
    """Coarse data whose interpolant crosses 0 dB twice in one interval and -180 deg twice in another.

    ``log|L|`` and ``arg(-L)`` are quadratics in ``log f`` (which the splines
    reproduce) peaking ``peak`` above the curve between two samples that lie
    ``below`` under it, so no sample shows these crossings. Returns ``f, L`` and
    the crossings of the interpolant [Hz]: ``(gain crossovers, phase crossovers)``.
    """
    x = np.linspace(math.log(0.3), math.log(30.0), n)
    h = 0.5 * (x[1] - x[0])
    xm, xp = x[n // 3] + h, x[2 * n // 3] + h
    c = (peak + below) / h ** 2
    d = h * math.sqrt(peak / (peak + below))
    L = _polar(peak - c * (x - xm) ** 2, -math.pi - 0.1 * (peak - c * (x - xp) ** 2) / c)
    return np.exp(x), L, (np.exp([xm - d, xm + d]), np.exp([xp - d, xp + d]))


def _assert_same(a, b, rel):
    assert a.crossovers_hz == pytest.approx(b.crossovers_hz, rel=rel)
    assert a.phase_margins_deg == pytest.approx(b.phase_margins_deg, abs=100 * rel)
    assert a.phase_crossovers_hz == pytest.approx(b.phase_crossovers_hz, rel=rel)
    assert a.gain_margins_db == pytest.approx(b.gain_margins_db, abs=100 * rel)
    assert a.modulus_margin == pytest.approx(b.modulus_margin, rel=10 * rel)


def _densified(f, L, k):
    fd = np.geomspace(f[0], f[-1], (f.size - 1) * k + 1)
    fd[::k] = f
    return fd, FrdInterpolant(f, L)(fd)


BUMPS = dict(n=st.integers(8, 30), peak=st.floats(1e-3, 0.05), below=st.floats(1e-3, 0.05))


@SETTINGS
@given(k=st.integers(2, 5), **BUMPS)
def test_margins_do_not_depend_on_the_density_of_samples_taken_from_the_interpolant(n, peak, below, k):
    f, L, (fc, fp) = _bump_data(n, peak, below)
    m = loop_margins(_densified(f, L, k))
    assert m.crossovers_hz == pytest.approx(tuple(fc), rel=1e-9)
    assert m.phase_crossovers_hz == pytest.approx(tuple(fp), rel=1e-9)
    _assert_same(loop_margins(_densified(f, L, 2 * k + 1)), m, rel=1e-9)


def test_a_phase_crossing_of_data_in_the_last_decade_is_kept_however_small_the_loop_is_there():
    f, L, (fc, fp) = _bump_data(26, 0.046875, 0.046875)  # |L| ~ 1e-40 of its peak at the second crossing
    m = loop_margins(_densified(f, L, 2))
    assert m.phase_crossovers_hz == pytest.approx(tuple(fp), rel=1e-9)


@SETTINGS
@given(**BUMPS)
def test_margins_do_not_change_when_the_interpolant_crossings_are_inserted_as_exact_samples(n, peak, below):
    f, L, (fc, fp) = _bump_data(n, peak, below)
    interp = FrdInterpolant(f, L)
    on_curve = [v / abs(v) for v in interp(fc)] + [complex(-abs(v), 0.0) for v in interp(fp)]  # 0.0 dB, Im L = 0
    f2, L2 = np.r_[f, fc, fp], np.r_[L, on_curve]
    order = np.argsort(f2)
    m = loop_margins((f2[order], L2[order]))  # neighbouring samples exactly on the curve
    assert m.crossovers_hz == pytest.approx(tuple(fc), rel=1e-12)
    assert m.phase_crossovers_hz == pytest.approx(tuple(fp), rel=1e-12)
    _assert_same(m, loop_margins(_densified(f, L, 3)), rel=1e-9)
