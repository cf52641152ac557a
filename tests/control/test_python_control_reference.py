"""stagelab's margins on python-control's published reference cases, within python-control's tolerances.

The cases (systems, data and expected values) are in
tests/data/python_control/margin_reference.toml, each with its source file and
test name in python-control. stagelab's modulus-margin list is compared with
python-control's (local minima of |1 + L| at 0 < w); stagelab's headline
``modulus_margin`` also covers the ends of the axis, which python-control
leaves out, and is checked separately.
"""

import math

import control as ct
import numpy as np
import pytest
from numpy.testing import assert_allclose

from reference_cases import CASES, TWO_PI, margin_tuple, stability_margins_tuple, stagelab_values, system
from stagelab.control import loop_margins
from stagelab.control.loopdata import read_response


def _tol(case, key="atol"):
    return {"atol": case.get(key, 0.0), "rtol": case.get("rtol", 1e-7 if key != "atol" else 0.0)}


def _check_returnall(case, got):
    ref = case["expected"]["returnall"]
    tol = {"atol": case.get("returnall_atol", case.get("atol", 0.0)), "rtol": case.get("returnall_rtol", 0.0)}
    for key, want in ref.items():
        want = np.atleast_1d(np.asarray(want, dtype=float))
        have = np.asarray(got["all"][key], dtype=float)
        assert have.shape == want.shape, (key, have, want)
        assert_allclose(have, want, **tol, err_msg=key)


TSYS = [f"tsys{i}" for i in range(1, 8)]


def _tsys_test(name):
    case = CASES[name]
    got = stagelab_values(loop_margins(system(case)))
    assert_allclose(stability_margins_tuple(got), case["expected"]["stability_margins"], atol=case["atol"])
    _check_returnall(case, got)
    # test_stability_margins_omega: the FRD of the system on logspace(-2, 2, 2000)
    frd = ct.frd(system(case), np.logspace(-2, 2, 2000))
    got_frd = stagelab_values(loop_margins(frd))
    assert_allclose(stability_margins_tuple(got_frd), case["expected"]["stability_margins"], atol=case["atol_frd"])
    # python-control's own interpolation of the FRD (splines of Re L and Im L)
    got_reim = stagelab_values(loop_margins(frd, interpolation="re-im"))
    assert_allclose(stability_margins_tuple(got_reim), case["expected"]["stability_margins"], atol=case["atol_frd"])


def test_python_control_margin_tsys1():
    _tsys_test("tsys1")


def test_python_control_margin_tsys2():
    _tsys_test("tsys2")


def test_python_control_margin_tsys3():
    _tsys_test("tsys3")


def test_python_control_margin_tsys4():
    _tsys_test("tsys4")


def test_python_control_margin_tsys5():
    _tsys_test("tsys5")


def test_python_control_margin_tsys6():
    _tsys_test("tsys6")


def test_python_control_margin_tsys7():
    _tsys_test("tsys7")


ZMORE = [n for n in CASES if n.startswith("zmore_")]


@pytest.mark.parametrize("name", ZMORE)
def test_python_control_margin_zmore(name):
    case = CASES[name]
    got = stagelab_values(loop_margins(system(case)))
    assert_allclose(margin_tuple(got), case["expected"]["margin"], atol=case["atol"])
    if "returnall" in case["expected"]:
        _check_returnall(case, got)


def test_python_control_margin_zmore_example21_negative_dc_gain_crossover_at_zero():
    m = loop_margins(system(CASES["zmore_example21_K1"]))
    assert m.gain_margin_hz == 0.0 and 10 ** (m.gain_margin_db / 20) == pytest.approx(0.01, rel=1e-9)
    assert m.phase_crossovers_hz[0] == 0.0


DISCRETE = [n for n in CASES if n.startswith("discrete_")]


@pytest.mark.parametrize("name", DISCRETE)
def test_python_control_margin_discrete(name):
    case = CASES[name]
    m = loop_margins(system(case))
    assert m.f_range_hz[1] == pytest.approx(0.5 / case["system"]["dt"], rel=1e-8)
    got = stagelab_values(m)
    assert_allclose(stability_margins_tuple(got), case["expected"]["stability_margins"], rtol=case["rtol"])


def test_python_control_margin_testCombi01():
    case = CASES["testCombi01"]
    got = stagelab_values(loop_margins(system(case)))
    assert_allclose(margin_tuple(got), case["expected"]["margin"], rtol=case["rtol"])


@pytest.mark.filterwarnings(r"ignore:connect\(\) is deprecated:FutureWarning")
def test_python_control_margin_testCombi01_satellite_written_out_equals_connect():
    from control.matlab import append, connect

    s = ct.tf([1, 0], [1])
    sat0 = append(ct.ss(1 / (400 * s)), ct.ss(1 / s), 10, 5, ct.ss(1 / (1000 * s)), ct.ss(1 / s))
    Q = [[1, -3, -4], [2, 1, 0], [3, 2, -6], [4, 1, -5], [5, 3, 4], [6, 5, 0]]
    Hp = ct.tf(np.array([0, 0, 0, 1]) * connect(sat0, Q, [1], [1, 2, 5, 6]))
    w = np.logspace(-3, 1, 50)
    written = (5 * s + 10) / (s**2 * (400000 * s**2 + 7000 * s + 14000))
    assert_allclose(Hp(1j * w), written(1j * w), rtol=1e-8)


@pytest.mark.parametrize("name", ["frd_indexing_gain_margin", "frd_indexing_phase_margin",
                                  "frd_indexing_stability_margin"])
def test_python_control_margin_frd_indexing(name):
    case = CASES[name]
    got = stagelab_values(loop_margins(system(case)))
    _check_returnall(case, got)
    _check_returnall(case, stagelab_values(loop_margins(system(case), interpolation="re-im")))


def test_python_control_margin_frd_measured_38_points():
    """test_frd: python-control reports 44.55 deg from cubic splines of Re L and Im L over omega.

    The crossover lies between the samples at 0.3 and 0.4 Hz; stagelab's
    log-magnitude / unwrapped-phase splines give 44.14 deg, and every
    interpolation in those coordinates (linear 43.7, PCHIP 44.35, Akima 44.1,
    quintic 44.14) lies within 0.5 deg. On smooth plants sampled at these 38
    frequencies and rounded like the data (0.1 dB, 1 deg) the log-polar
    splines are the more accurate of the two
    (:func:`test_log_polar_splines_beat_re_im_splines_on_the_38_point_grid`).
    """
    case = CASES["frd_measured_38_points"]
    m = loop_margins(system(case))
    assert m.interpolation and m.source == "data"
    assert m.phase_margin_deg == pytest.approx(case["expected"]["pm"], abs=0.5)
    assert m.phase_margin_deg == pytest.approx(44.14, abs=0.01)
    # the same loop as plant data times the exact controller (the way the tuner forms it)
    s = case["system"]
    P = (s["f"], 10 ** (np.asarray(s["gain_db"]) / 20) * np.exp(1j * np.radians(s["phase_deg"])))
    L = read_response(P).series(lambda f: (1 + 1.9j * TWO_PI * np.asarray(f)) / (1j * TWO_PI * np.asarray(f)) ** 2)
    assert loop_margins(L).phase_margin_deg == pytest.approx(44.14, abs=0.01)


def _test_frd_loop(case):
    """test_frd's loop as python-control builds it: FRD(smooth=True) * (1 + 1.9 s) / s^2."""
    s = case["system"]
    w = TWO_PI * np.asarray(s["f"])
    P = 10 ** (np.asarray(s["gain_db"]) / 20) * np.exp(1j * np.radians(s["phase_deg"]))
    S = ct.tf([1, 0], [1])
    return ct.FrequencyResponseData(P, w, smooth=True) * ct.tf(s["controller_num"], [1]) / S**2


def test_python_control_margin_frd_measured_38_points_with_python_controls_interpolation():
    """interpolation="re-im" is python-control's FRD interpolant: test_frd's 44.55 deg at its 0.01 deg."""
    case = CASES["frd_measured_38_points"]
    m = loop_margins(system(case), interpolation="re-im")
    assert m.source == "data" and "Re L" in m.interpolation
    assert m.phase_margin_deg == pytest.approx(case["expected"]["pm"], abs=case["atol"])
    loop = _test_frd_loop(case)
    want = ct.stability_margins(loop, returnall=True)
    got = stagelab_values(m)
    for key, ref in zip(("gm", "pm", "sm", "wpc", "wgc", "wms"), want):
        assert_allclose(got["all"][key], ref, rtol=1e-7, err_msg=key)
    # the python-control FRD itself, given directly
    assert loop_margins(loop, interpolation="re-im").phase_margin_deg == pytest.approx(want[1][0], abs=1e-9)


def test_log_polar_splines_beat_re_im_splines_on_the_38_point_grid():
    from scipy import optimize
    from scipy.interpolate import splev, splprep


    case = CASES["frd_measured_38_points"]
    f = np.asarray(case["system"]["f"])
    w = TWO_PI * f
    CG = lambda ww: (1 + 1.9j * ww) / (1j * ww) ** 2  # noqa: E731
    rng = np.random.default_rng(1)
    err_lp, err_ri = [], []
    for _ in range(30):
        wn, z, tau = TWO_PI * rng.uniform(0.5, 1.2), rng.uniform(0.3, 0.7), rng.uniform(0.0, 0.06)
        P = lambda ww: np.exp(-1j * ww * tau) * wn**2 / ((1j * ww) ** 2 + 2j * z * wn * ww + wn**2)  # noqa: E731
        # the exact loop over the band of the data: its one gain crossover lies there, and above it the
        # delay adds only phase crossings (the same margins within 1e-12 deg as over the default 0.1 mHz .. 5 kHz)
        truth = loop_margins(lambda fh: P(TWO_PI * np.asarray(fh)) * CG(TWO_PI * np.asarray(fh)),
                             f_min=f[0], f_max=f[-1])
        if len(truth.crossovers_hz) != 1:
            continue
        Pd = P(w)
        Pd = 10 ** (np.round(20 * np.log10(abs(Pd)), 1) / 20) * np.exp(1j * np.radians(
            np.round(np.degrees(np.unwrap(np.angle(Pd))))))
        Ld = Pd * CG(w)
        err_lp.append(loop_margins((f, Ld)).phase_margin_deg - truth.phase_margin_deg)
        tck, _ = splprep([Ld.real, Ld.imag], u=w, k=3, s=0)
        Ls = lambda ww: complex(*splev(ww, tck))  # noqa: E731
        j = int(np.nonzero(np.diff(np.sign(np.abs(Ld) - 1)))[0][0])
        wc = optimize.brentq(lambda ww: abs(Ls(ww)) - 1, w[j], w[j + 1])
        err_ri.append(np.degrees(np.angle(Ls(wc))) + 180 - truth.phase_margin_deg)
        assert read_response((f, Ld)).interpolation
    rms = lambda e: math.sqrt(np.mean(np.square(e)))  # noqa: E731
    assert len(err_lp) >= 20
    assert rms(err_lp) < 0.6 * rms(err_ri)


PHASE_CROSSOVER = [n for n in CASES if n.startswith("phase_crossover_")]


@pytest.mark.parametrize("name", PHASE_CROSSOVER)
def test_python_control_margin_phase_crossover_frequencies(name):
    case = CASES[name]
    m = loop_margins(system(case))
    ref = case["expected"]["real_axis"]
    neg = [(w, g) for w, g in zip(ref["omega"], ref["gain"]) if g < 0]
    neg.sort()
    assert_allclose([TWO_PI * f for f in m.phase_crossovers_hz], [w for w, _ in neg], atol=case["atol"])
    assert_allclose([-(10 ** (-g / 20)) for g in m.gain_margins_db], [g for _, g in neg], atol=case["atol"])


def test_discrete_phase_crossover_at_nyquist_is_reported():
    """L(z) = 0.5/z is -0.5 at z = -1: gain margin 2 at Nyquist (python-control 0.10.2 lists none,
    its z-plane filter keeps 0 <= arg z < pi only)."""
    m = loop_margins(ct.tf([0.5], [1, 0], 1e-3))
    assert m.phase_crossovers_hz == (500.0,)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(2), abs=1e-12)


def test_frd_phase_crossover_across_a_resonance_between_samples_is_found():
    """A zeta = 0.004 mode between two samples of a 100-per-decade FRD: the phase passes -180 deg while Re L
    changes sign within the interval (python-control 0.10.2 drops it: it tests Re L <= 0 at the left sample)."""
    G = ct.tf([4.788, 1.276], [0.1865, 1.499, 3.013, 2.688, 4.733, 0])
    exact = loop_margins(G)
    w = np.geomspace(0.2665 / 30, 5.3606 * 30, 425)
    for how in ("log-polar", "re-im"):
        m = loop_margins(ct.frd(G, w), interpolation=how)
        assert len(m.phase_crossovers_hz) == len(exact.phase_crossovers_hz) == 1
        assert m.phase_crossovers_hz[0] == pytest.approx(exact.phase_crossovers_hz[0], rel=1e-2)


def test_frd_phase_crossover_bracketed_by_a_jump_of_more_than_180_deg_is_found():
    """8 points per decade: arg(-L) goes from -60 to +129 deg between two samples with Re L < 0 on the
    left; on the spline that is a crossing of the negative real axis (python-control finds it too).

    The spline also crosses the axis twice between the samples at 0.0162 and 0.0217 rad/s, with the
    same sign of arg(-L) at both: python-control 0.10.2 lists neither, stagelab both (a dense scan of
    the spline has all four)."""
    G = ct.tf([5.37, 0.9684, 0.2835, 0.0496, 0.001685], [1, 0.6049, 0.2027, 0.02082, -0.001464, 1.082e-06, -1.573e-07])
    r = np.abs(np.r_[G.poles(), G.zeros()])
    w = np.geomspace(r.min() / 30, r.max() * 30, max(8, int(8 * math.log10(900 * r.max() / r.min()))))
    frd = ct.frd(G, w)
    want = ct.stability_margins(frd, returnall=True)
    m = loop_margins(frd, interpolation="re-im")
    wpc = np.array([TWO_PI * f for f in m.phase_crossovers_hz])
    gm = np.array([10 ** (g / 20) for g in m.gain_margins_db])
    pc = np.array([np.argmin(np.abs(wpc - v)) for v in want[3]])
    assert_allclose(wpc[pc], want[3], rtol=1e-7)
    assert_allclose(gm[pc], want[0], rtol=1e-7)
    fi = np.geomspace(w[0], w[-1], 400_001) / TWO_PI
    H = read_response(frd, interpolation="re-im")(fi)
    a = np.angle(-H)
    dense = TWO_PI * fi[1:][(np.sign(a[:-1]) * np.sign(a[1:]) < 0) & (np.abs(np.diff(a)) < 1) & (H.real[1:] < 0)]
    assert_allclose(wpc, dense, rtol=1e-4)
