"""tune(): crossover and phase margin met; notch placement; clear errors."""

import math

import control as ct
import numpy as np
import pytest

from stagelab.control import Notch, loop_margins, place_notches, tune, tune_worst_case
from stagelab.errors import ModelError, StageConfigError

FS = 10_000.0
NOTCHES = (Notch(245, 0.006, 0.25), Notch(325, 0.01, 0.13), Notch(930, 0.1, 0.25), Notch(2375, 0.003, 0.8))


def _di(f):
    return 1.0 / (2j * np.pi * np.asarray(f)) ** 2


@pytest.mark.parametrize("fc,pm", [(80.0, 40.0), (80.0, 50.0), (40.0, 35.0)])
def test_tuned_continuous_loop_meets_targets_on_double_integrator_with_notches(fc, pm):
    r = tune(_di, fc, pm, NOTCHES)
    m = r.margins
    assert m.crossover_hz == pytest.approx(fc, rel=0.02)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1.0)
    assert min(r.pid.kp, r.pid.ki, r.pid.kd, r.pid.tf) > 0
    # independent check of the achieved loop
    L = lambda f: r.controller.frequency_response(f) * _di(f)  # noqa: E731
    assert abs(L([fc])[0]) == pytest.approx(1.0, rel=1e-9)
    assert np.degrees(np.angle(L([fc])[0])) + 180 == pytest.approx(pm, abs=1e-6)


def test_tuned_discrete_loop_with_delay_meets_targets_and_is_stable():
    s = ct.tf("s")
    G = 1 / (s**2 + 2.0 * s + (2 * math.pi * 5) ** 2)  # unit-mass channel with a weak spring
    r = tune(G, 80.0, 40.0, NOTCHES, fs=FS, delay=True)
    assert r.discrete is not None and r.discrete.delay
    assert r.margins.crossover_hz == pytest.approx(80.0, rel=0.02)
    assert r.margins.phase_margin_deg == pytest.approx(40.0, abs=1.0)
    # the continuous design alone would miss the discrete target (the correction matters)
    rc = tune(G, 80.0, 40.0, NOTCHES)
    Gd = ct.c2d(ct.ss(G), 1 / FS, "zoh")
    dd = rc.controller.discretize(FS, delay=True)
    mc = loop_margins(lambda f: dd.frequency_response(f) * Gd(np.exp(2j * np.pi * np.asarray(f) / FS)).ravel(), fs=FS)
    assert abs(mc.phase_margin_deg - 40.0) > 1.0


def test_tune_matches_pidtune_structure_series_to_parallel():
    r = tune(_di, 80.0, 45.0)
    p = r.pid
    # series form: zero pair at wi and wz, pole at wp = alpha wc
    wc = 2 * math.pi * 80.0
    assert 1 / p.tf == pytest.approx(r.alpha * wc, rel=1e-12)
    zeros = np.sort(np.roots(r.controller.sos()[0, :3]).real)
    assert zeros == pytest.approx(np.sort([-wc / 10, -wc / r.alpha]), rel=1e-9)


def test_tune_refuses_unstable_plant():
    s = ct.tf("s")
    with pytest.raises(ModelError, match="unstable"):
        tune(1 / (s**2 - 100.0), 80.0, 40.0)


def test_tune_refuses_notch_above_nyquist():
    with pytest.raises(StageConfigError, match="Nyquist"):
        tune(_di, 80.0, 40.0, [Notch(6000.0, 0.1, 0.1)], fs=FS)


def test_tune_refuses_unreachable_phase_margin_instead_of_negative_gains():
    # a 1/s plant already has -90 deg: PM 40 needs negative derivative lead
    with pytest.raises(ModelError, match="phase lead"):
        tune(lambda f: 1 / (2j * np.pi * np.asarray(f)), 80.0, 40.0)
    # too much lead: a notch eats the phase at crossover
    with pytest.raises(ModelError, match="phase lead"):
        tune(_di, 80.0, 80.0, [Notch(100.0, 0.01, 0.5)])


@pytest.mark.parametrize("kw", [dict(fc=-1.0, phase_margin=40.0), dict(fc=80.0, phase_margin=95.0)])
def test_tune_bad_numbers(kw):
    with pytest.raises(StageConfigError, match="received"):
        tune(_di, **kw)


def test_place_notches_finds_structural_modes_given_as_data():
    modes = [(260.0, 0.01, 0.05), (720.0, 0.005, 0.03), (1900.0, 0.02, 0.1)]  # f [Hz], zeta, modal gain
    f = np.geomspace(10, 4000, 8000)
    s = 2j * np.pi * f
    rigid = 1 / s**2
    H = rigid.copy()
    for fm, z, g in modes:
        wm = 2 * np.pi * fm
        H = H + g / (s**2 + 2 * z * wm * s + wm**2)  # flexible mode beside the rigid-body mass line
    notches = place_notches(f, H, nominal=lambda f: 1 / (2j * np.pi * f) ** 2, f_min=150.0)
    assert len(notches) == 3
    for n, (fm, z, g) in zip(notches, modes):
        assert n.f0 == pytest.approx(fm, rel=0.02)
        assert 0 < n.depth < 1
    # the notched response stays within a few dB of the rigid body above f_min
    N = np.ones_like(H)
    for n in notches:
        N = N * n.frequency_response(f)
    sel = f > 150
    assert np.max(20 * np.log10(np.abs(H * N / rigid))[sel]) < 3.0
    assert np.max(20 * np.log10(np.abs(H / rigid))[sel]) > 7.0


def test_place_notches_without_nominal_and_none_found():
    f = np.geomspace(10, 4000, 4000)
    H = 1 / (2j * np.pi * f) ** 2
    assert place_notches(f, H) == ()


# ------------------------------------------------ stability checks and FRD plants
def _s(f):
    return 2j * np.pi * np.asarray(f, dtype=float)


@pytest.mark.parametrize("a2", [100.0, (2 * math.pi * 30.0) ** 2, (2 * math.pi * 200.0) ** 2])
def test_tune_refuses_unstable_callable_plant(a2):
    # 1/(s^2 - a^2) has a pole at s = +a; as a callable there are no poles to inspect, the Nyquist count
    # of the tuned loop gives it away (counter-clockwise encirclement) or shows the closed loop unstable
    with pytest.raises(ModelError, match="unstable"):
        tune(lambda f: 1 / (_s(f) ** 2 - a2), 80.0, 40.0)


def test_tune_refuses_unstable_frd_plant():
    f = np.geomspace(0.1, 5000, 4000)
    with pytest.raises(ModelError, match="unstable pole"):
        tune((f, 1 / (_s(f) ** 2 - 100.0)), 80.0, 40.0)
    with pytest.raises(ModelError, match="unstable pole"):
        tune(ct.frd(1 / (_s(f) ** 2 - 100.0), 2 * np.pi * f), 80.0, 40.0)


def test_nyquist_count_equals_closed_loop_pole_count():
    from stagelab.control import Controller, PID, nyquist_count, to_control

    c = Controller(PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4), NOTCHES)
    s = ct.tf("s")
    for g in (0.01, 1.0, 3.0, 30.0):
        cl = ct.feedback(g * to_control(c) * ct.ss(1 / s**2), 1)
        z = int(np.sum(np.asarray(cl.poles()).real > 0))
        assert nyquist_count(lambda f: g * c.frequency_response(f) * _di(f)).encirclements == z, g
    # discrete: ZOH plant, Tustin controller, delay
    d = c.discretize(FS, delay=True)
    G = ct.c2d(ct.tf([1], [1, 0, 0]), 1 / FS, "zoh")
    for g in (1.0, 30.0):
        cl = ct.feedback(g * ct.ss(to_control(d)) * ct.ss(G), 1)
        z = int(np.sum(np.abs(np.asarray(cl.poles())) > 1))
        n = nyquist_count(lambda f: g * d.frequency_response(f) * G(np.exp(2j * np.pi * np.asarray(f) / FS)).ravel(),
                          fs=FS)
        assert n.encirclements == z and n.integrators == 3, g


def test_tune_on_frd_data_meets_targets_and_agrees_with_python_control():
    # a measured-style decoupled channel: unit mass, weak spring, one structural mode, as data
    f = np.geomspace(0.5, 4000, 6000)
    s = _s(f)
    wm = 2 * np.pi * 1500.0
    H = 1 / (s**2 + 2 * s + (2 * np.pi * 5) ** 2) + 0.02 / (s**2 + 2 * 0.01 * wm * s + wm**2)
    for plant in ((f, H), ct.frd(H, 2 * np.pi * f)):
        r = tune(plant, 80.0, 45.0, NOTCHES)
        assert r.margins.crossover_hz == pytest.approx(80.0, rel=0.02)
        assert r.margins.phase_margin_deg == pytest.approx(45.0, abs=1.0)
        # python-control on the same loop data, independent margin code
        L = r.controller.frequency_response(f) * H
        gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.frd(L, 2 * np.pi * f))
        assert pm == pytest.approx(45.0, abs=1.0) and wgc / (2 * np.pi) == pytest.approx(80.0, rel=0.02)
    with pytest.raises(StageConfigError, match="outside the plant data"):
        tune((f, H), 6000.0, 40.0)
    with pytest.raises(StageConfigError, match="frequency-response data"):
        tune((f[:10], H[:10]), 80.0, 40.0)


def test_tuned_loop_agrees_with_python_control_stability_margins():
    s = ct.tf("s")
    G = 1 / (s**2 + 2.0 * s + (2 * math.pi * 5) ** 2)
    from stagelab.control import to_control

    r = tune(G, 80.0, 40.0, NOTCHES)
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.series(to_control(r.controller), ct.ss(G)))
    assert wgc / (2 * math.pi) == pytest.approx(80.0, rel=0.02)
    assert pm == pytest.approx(40.0, abs=1.0)
    assert r.margins.modulus_margin == pytest.approx(sm, rel=1e-4)


def test_frd_csv_round_trip_and_errors(tmp_path):
    from stagelab.linear.frd import FRD, read_frd_csv, write_frd_csv

    f = np.geomspace(1, 1000, 50)
    H = 1 / _s(f) ** 2
    p = write_frd_csv(FRD(f, H), tmp_path / "g.csv", comment="test")
    back = read_frd_csv(p)
    f2, H2 = back.freqs_hz, back.siso
    assert np.array_equal(f2, f) and np.array_equal(H2, H)
    q = tmp_path / "g_db.csv"
    q.write_text("f_hz,mag_db,phase_deg\n" + "\n".join(
        f"{a:.17g},{20 * np.log10(abs(b)):.17g},{np.degrees(np.angle(b)):.17g}" for a, b in zip(f, H)))
    assert np.allclose(read_frd_csv(q).siso, H, rtol=1e-12)
    bad = tmp_path / "bad.csv"
    bad.write_text("freq,x\n1,2\n")
    with pytest.raises(StageConfigError, match="expected f_hz"):
        read_frd_csv(bad)
    with pytest.raises(StageConfigError, match="cannot read"):
        read_frd_csv(tmp_path / "missing.csv")


def _mass_lines(gains):
    """Mass lines g / s^2 (a plant set whose gain spreads the crossovers)."""
    return [lambda f, g=g: g / (2j * np.pi * np.asarray(f, float)) ** 2 for g in gains]


def test_worst_case_tuning_meets_the_target_on_every_plant():
    notches = (Notch(400.0, 0.05, 0.2),)
    r = tune_worst_case(_mass_lines((1.0, 1.3)), 80.0, 40.0, notches)
    assert r.met and r.worst_phase_margin_deg >= 40.0
    lo, hi = r.crossover_range_hz
    assert lo == pytest.approx(80.0, rel=1e-6) and 80.0 < hi < 100.0
    # independent check: python-control's margins of each loop as a transfer function
    c = r.controller
    num, den = np.array([1.0]), np.array([1.0])
    for row in c.sos():
        num, den = np.polymul(num, row[:3]), np.polymul(den, row[3:])
    for g, m in zip((1.0, 1.3), r.margins):
        gm, pm, _, _, wgc, _ = ct.stability_margins(ct.tf(g * num, np.polymul(den, [1.0, 0.0, 0.0])))
        assert pm == pytest.approx(m.phase_margin_deg, abs=1e-3) and wgc / (2 * np.pi) >= 80.0 * (1 - 1e-6)


def test_worst_case_tuning_says_when_the_target_is_out_of_reach():
    heavy = tuple(Notch(f0, 0.01, 0.8) for f0 in (150.0, 200.0, 260.0))  # wide notches: much phase lag at 80 Hz
    r = tune_worst_case(_mass_lines((1.0, 1.5)), 80.0, 60.0, heavy, tune_notches=True)
    assert not r.met and r.worst_phase_margin_deg < 60.0
    assert r.depth_exponents == (0.5, 0.5, 0.5)  # the shallowest notches allowed give the best worst case
    assert min(m.crossover_hz for m in r.margins) >= 80.0 * (1 - 1e-6)


def test_notch_depth_tuning_gives_up_depth_only_where_the_crossover_pays_for_it():
    near, far = Notch(220.0, 0.02, 0.6), Notch(3000.0, 0.02, 0.2)  # a wide notch lagging at 80 Hz, a remote one
    plants = _mass_lines((1.0,))
    fixed = tune_worst_case(plants, 80.0, 53.0, (near, far))
    assert not fixed.met and fixed.worst_phase_margin_deg < 53.0
    r = tune_worst_case(plants, 80.0, 53.0, (near, far), tune_notches=True)
    assert r.met and r.worst_phase_margin_deg >= 53.0
    assert min(r.crossover_range_hz) >= 80.0 * (1 - 1e-6)
    b_near, b_far = r.depth_exponents
    assert 0.5 <= b_near < 1.0 and b_far == 1.0  # each notch its own depth; the remote one keeps the file's
    tuned_near, tuned_far = r.controller.notches
    assert tuned_far == far
    assert (tuned_near.f0, tuned_near.width) == (near.f0, near.width)
    assert tuned_near.depth == pytest.approx(near.depth ** b_near, rel=1e-12) and near.depth < tuned_near.depth
