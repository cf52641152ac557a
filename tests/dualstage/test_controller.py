"""Dual-stage controller: Table 1, loop analysis, coarse stage, export."""

import math
import warnings

import numpy as np
import pytest

from stagelab.control import PID, Controller, freqresp_discrete, read_json, to_control, write_json
from stagelab.dualstage.control.controller import CoarseStageController, build_control
from stagelab.dualstage.control.export import export_document
from stagelab.dualstage.control.loops import analyze_loops, mimo_closed_loop_poles
from stagelab.dualstage.control.spec import read_controller
from stagelab.dualstage.control.tuning import tune_channel, tune_control
from stagelab.errors import StageConfigError

#: Table 1's controller, as the bundled stage file holds it.
TABLE1 = read_controller("pechgraber2025")
TABLE1_PID = TABLE1.channels[0].pid
TABLE1_NOTCHES = TABLE1.channels[0].notches


def table1_controller():
    return TABLE1.channels[0]


@pytest.fixture(scope="module")
def ctrl(table1_control):
    return table1_control


def test_table1_notch_reconstruction():
    assert len(TABLE1_NOTCHES) == 14
    assert [n.f0 for n in TABLE1_NOTCHES][:3] == [245.0, 325.0, 454.0]
    assert TABLE1_NOTCHES[7].depth == 0.316 and TABLE1_NOTCHES[7].width == 0.08
    assert TABLE1_NOTCHES[13].depth == 0.003 and TABLE1_NOTCHES[13].width == 0.8
    assert min(n.f0 for n in TABLE1_NOTCHES) > 240.0  # "structural modes beyond 240 Hz"
    # plausibility of the 8 + 6 reading: every D_i is a notch depth of -10 ... -50 dB in 5 dB steps,
    # 10^(-n/4), rounded to the printed digits (0.316, 0.178, 0.1, 0.056, 0.032, 0.018, 0.01, 0.006, 0.003)
    for nt in TABLE1_NOTCHES:
        k = round(-4 * math.log10(nt.depth))
        exact = 10 ** (-k / 4)
        printed_decimals = len(f"{nt.depth:g}".split(".")[1])
        assert 2 <= k <= 10 and round(exact, printed_decimals) == nt.depth, (nt, exact)


def test_table1_loop_table_continuous(table1_loops):
    a = table1_loops()
    j = a.to_json()
    assert set(j) == {"stiction", "sliding", "mimo_stable"}
    assert set(j["stiction"]) == set(j["sliding"]) == {"yaw", "pitch", "translation"}
    assert set(j["stiction"]["yaw"]) == {"crossover_hz", "phase_margin_deg", "gain_margin_db", "modulus_margin"}
    assert a.details()["siso_stable"]["sliding"]["translation"] is True
    for reg in ("stiction", "sliding"):
        for ch, m in a.margins[reg].items():
            assert 65.0 < m.crossover_hz < 95.0, (reg, ch)  # paper: f_c = 80 Hz
            assert 20.0 < m.phase_margin_deg < 45.0
            assert a.siso_stable[reg][ch]
    assert j["mimo_stable"] is True


def test_table1_loop_table_discrete_close_to_continuous(ctrl, table1_loops):
    c = table1_loops()
    d0 = table1_loops(discrete=True, fs=10_000.0)
    d1 = table1_loops(discrete=True, fs=10_000.0, delay=True)
    for reg in ("stiction", "sliding"):
        for ch in ctrl.channels:
            mc, m0, m1 = c.margins[reg][ch], d0.margins[reg][ch], d1.margins[reg][ch]
            assert m0.crossover_hz == pytest.approx(mc.crossover_hz, rel=0.01)
            # ZOH (half a sample of lag) is nearly offset by the Tustin PID's phase at crossover
            assert m0.phase_margin_deg == pytest.approx(mc.phase_margin_deg, abs=1.0)
            assert m0.phase_margin_deg < mc.phase_margin_deg
            # the computation delay costs exactly one sample of phase at crossover
            assert m0.phase_margin_deg - m1.phase_margin_deg == pytest.approx(360 * m1.crossover_hz / 10_000.0,
                                                                              abs=0.05)
    assert d1.all_mimo_stable


def test_mimo_instability_is_detected(ctrl):
    # a 20x gain pushes the loops past their gain margin
    p1 = TABLE1_PID
    hot = Controller(PID(p1.kp * 20, p1.ki * 20, p1.kd * 20, p1.tf), TABLE1_NOTCHES)
    p = mimo_closed_loop_poles(ctrl.stiction, (hot, hot, hot))
    assert np.max(p.real) > 0
    p = mimo_closed_loop_poles(ctrl.stiction, ctrl.controllers)
    assert np.max(p.real) < 0


def test_tuned_controller_has_better_margins_at_same_crossover(table1_loops):
    ctrl, res = tune_control(80.0, 40.0, stage="pechgraber2025", spec=TABLE1, on="unit-mass")
    assert res["all"].margins.crossover_hz == pytest.approx(80.0, rel=0.02)
    a = analyze_loops(ctrl)
    base = table1_loops()
    for reg in ("stiction", "sliding"):
        for ch in ctrl.channels:
            # channels with a spring cross over a little higher than the mass line, as with Table 1's controller
            assert a.margins[reg][ch].crossover_hz == pytest.approx(base.margins[reg][ch].crossover_hz, rel=0.1)
            assert a.margins[reg][ch].modulus_margin > base.margins[reg][ch].modulus_margin
            assert a.margins[reg][ch].phase_margin_deg > base.margins[reg][ch].phase_margin_deg
    assert a.all_mimo_stable


def test_per_channel_tuning_meets_targets_in_its_regime():
    ctrl, res = tune_control(80.0, 40.0, stage="pechgraber2025", spec=TABLE1, on="stiction", fs=10_000.0,
                             delay=True)
    a = analyze_loops(ctrl, discrete=True, fs=10_000.0, delay=True)
    for ch in ctrl.channels:
        m = a.margins["stiction"][ch]
        assert m.crossover_hz == pytest.approx(80.0, rel=0.02)
        assert m.phase_margin_deg == pytest.approx(40.0, abs=1.0)
    assert a.all_mimo_stable


@pytest.mark.parametrize("on, fs", [("sliding", None), ("unit-mass", 10_000.0)])
def test_one_channel_tuned_alone_has_the_gains_of_all_channels_tuned(on, fs):
    _, res = tune_control(80.0, 40.0, stage="pechgraber2025", spec=TABLE1, on=on, notches=TABLE1_NOTCHES, fs=fs)
    base = build_control("pechgraber2025", TABLE1)
    for ch in (base.channels[:1] if on == "unit-mass" else base.channels):
        one = tune_channel(base, ch, 80.0, 40.0, on=on, notches=TABLE1_NOTCHES, fs=fs)
        assert one.pid == res["all" if on == "unit-mass" else ch].pid


def test_one_channel_tuning_refuses_an_unknown_channel_or_loop():
    base = build_control("pechgraber2025", TABLE1)
    with pytest.raises(StageConfigError, match="expected a channel yaw, pitch, translation, received 'roll'"):
        tune_channel(base, "roll", 80.0, 40.0, on="stiction")
    with pytest.raises(StageConfigError, match="expected on = 'unit-mass', 'stiction' or 'sliding', received 'all'"):
        tune_channel(base, "yaw", 80.0, 40.0, on="all")


def test_coarse_stage_eq30_in_rev_per_s():
    c = CoarseStageController(kp=1.35e3, pitch=0.01)
    assert c.feedforward(0.1, 0.1) == pytest.approx(10.0)  # 100 mm/s at 10 mm/rev = 10 rev/s
    assert c.command(1e-3, 0.1, 0.1) == pytest.approx(11.35)
    assert c.command_rad_s(0.0, 0.1, 0.1) == pytest.approx(20 * math.pi)
    assert c.crossover_hz == pytest.approx(1.35e3 * 0.01 / (2 * math.pi))
    assert CoarseStageController.for_crossover(2.0, 0.01).crossover_hz == pytest.approx(2.0)


def test_with_controller_keeps_the_plant_and_takes_the_new_channels_and_spec(ctrl):
    tuned = Controller(PID(kp=4.0e4, ki=TABLE1_PID.ki, kd=TABLE1_PID.kd, tf=TABLE1_PID.tf), TABLE1_NOTCHES)
    other = ctrl.with_controller(controllers=(tuned, *ctrl.controllers[1:]))
    assert other.stiction is ctrl.stiction and other.sliding is ctrl.sliding
    assert other.controllers == (tuned, *ctrl.controllers[1:]) and other.spec is ctrl.spec
    renamed = ctrl.spec.with_channels(other.controllers, name="tuned", fs=5000.0)
    moved = ctrl.with_controller(renamed)
    assert moved.controllers == other.controllers and moved.fs == 5000.0 and moved.spec.name == "tuned"
    assert moved.stiction is ctrl.stiction and moved.coarse == ctrl.coarse
    with pytest.raises(StageConfigError, match="expected a controller with this plant's decoupling"):
        ctrl.with_controller(read_controller("pechgraber2025"))
    with pytest.raises(StageConfigError, match="expected 3 Controller objects"):
        ctrl.with_controller(controllers=ctrl.controllers[:2])


def test_export_document_reproduces_controller_and_transforms(ctrl, tmp_path):
    doc = export_document(ctrl, 10_000.0, delay=True)
    back = read_json(write_json(tmp_path / "ds.json", doc))
    d = table1_controller().discretize(10_000.0, delay=True)
    f = np.geomspace(0.1, 4999, 300)
    for ch in ("yaw", "pitch", "translation"):
        got = freqresp_discrete(back["channels"][ch]["sos"], f, back["fs_hz"])
        assert np.max(np.abs(got / d.frequency_response(f) - 1)) < 1e-9
    assert np.allclose(back["matrices"]["U_inv_stiction"], ctrl.stiction.U_inv, rtol=1e-15)
    # W_r^-1 U^-T inverts the input map of Eq. (27): U^T W_r (W_r^-1 U^-T) = I (not a self-comparison)
    sl = ctrl.sliding
    assert np.allclose(sl.U.T @ sl.W @ back["matrices"]["force_sliding"], np.eye(3), atol=1e-12)
    assert np.allclose(back["matrices"]["U_inv_sliding"] @ sl.U, np.eye(3), atol=1e-12)
    assert back["scalars"]["coarse_kp_rev_per_s_per_m"] == 1.35e3
    assert back["meta"]["crossfade"]["w_sliding"][-1] == 1.0
    Tm, Tf = ctrl.transforms(0.5)
    assert np.allclose(Tm, 0.5 * (ctrl.stiction.U_inv + ctrl.sliding.U_inv))


def test_mimo_closed_loop_poles_match_python_control_feedback(ctrl):
    import control as ct

    md = ctrl.sliding
    A, B, C, D = md.statespace()
    G = ct.ss(A, B, C, D)
    c = Controller(TABLE1_PID, TABLE1_NOTCHES[:2])
    K = ct.append(*(to_control(c) for _ in range(3)))
    cl = ct.feedback(ct.series(K, G), np.eye(3))
    ref = np.sort_complex(np.asarray(cl.poles()))
    got = np.sort_complex(mimo_closed_loop_poles(md, (c, c, c)))
    assert got.shape == ref.shape
    assert np.allclose(got, ref, rtol=1e-6, atol=1e-6)


def test_python_control_systems_of_each_controller(ctrl):
    import control as ct

    f = np.geomspace(1, 4000, 200)
    w = 2 * np.pi * f
    ref = table1_controller().frequency_response(f)  # Eq. (33) section by section
    sys = ctrl.control_systems()
    assert set(sys) == {"yaw", "pitch", "translation"}
    for s in sys.values():
        assert isinstance(s, ct.StateSpace) and s.nstates == 30 and s.isctime()
        assert np.allclose(s(1j * w).ravel(), ref, rtol=1e-9)
    tf = ctrl.control_systems(form="tf")["yaw"]
    assert isinstance(tf, ct.TransferFunction) and np.allclose(tf(1j * w).ravel(), ref, rtol=1e-5)
    d = table1_controller().discretize(10_000.0, delay=True)
    z = np.exp(1j * w / 1e4)
    dsys = ctrl.control_systems(10_000.0, delay=True)["pitch"]
    assert dsys.dt == pytest.approx(1e-4) and dsys.nstates == 31  # 2 per section + 1 for the delay
    assert np.allclose(dsys(z).ravel(), d.frequency_response(f), rtol=1e-9)
    secs = ctrl.control_systems(10_000.0, form="sections", delay=True)["yaw"]
    assert len(secs) == 16 and all(isinstance(x, ct.TransferFunction) for x in secs)
    # the 31st-order polynomial in z loses the response; this is said, not hidden
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        ctrl.control_systems(10_000.0, form="tf", delay=True)
    assert any("inaccurate" in str(r.message) for r in rec)


@pytest.mark.parametrize("reg,i,discrete", [("stiction", 0, False), ("sliding", 2, False), ("stiction", 1, True),
                                             ("sliding", 2, True)])
def test_loop_table_margins_agree_with_python_control(ctrl, table1_loops, reg, i, discrete):
    """The loop table against python-control's own evaluation of the loop and its stability_margins (FRD)."""
    import control as ct

    a = table1_loops(discrete=discrete, fs=10_000.0, delay=True)
    md = ctrl.regime(reg)
    G = ct.ss(ct.tf([1.0], [1.0, md.D_prime[i, i], md.omega2[i]]))
    if discrete:
        C, G = ctrl.control_systems(10_000.0, delay=True)["yaw"], ct.c2d(G, 1e-4, "zoh")
        w = 2 * np.pi * np.geomspace(0.1, 4999.0, 15000)
    else:
        C = ctrl.control_systems()["yaw"]
        w = 2 * np.pi * np.geomspace(0.1, 5000.0, 15000)
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.frd(ct.series(G, C), w))
    m = a.margins[reg][ctrl.channels[i]]
    assert m.crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.02)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=0.02)
    assert m.modulus_margin == pytest.approx(sm, rel=1e-3)
