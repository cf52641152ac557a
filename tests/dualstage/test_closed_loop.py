"""The closed loop as a python-control system and the channel sensitivities, against independent python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest

from stagelab.control import to_control
from stagelab.dualstage import load
from stagelab.dualstage.closed_loop import DISTURBANCES, ERRORS, FORCES, NOISES, REFERENCES, closed_loop, sensitivities
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.spec import stage_controller
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError

F = np.array([2.0, 30.0, 85.0, 250.0, 900.0])


@pytest.fixture(scope="module")
def setup():
    st = load()
    return st, build_control(st, stage_controller(st))


def _resp(sys, out, inp, f):
    i, j = sys.output_labels.index(out), sys.input_labels.index(inp)
    return np.array([sys(2j * np.pi * x)[i, j] for x in f])


def test_closed_loop_is_labelled_and_stable(setup):
    st, ctrl = setup
    sys = closed_loop(st, ctrl, "stiction")
    assert sys.input_labels == [*REFERENCES, *DISTURBANCES, *NOISES]
    assert sys.output_labels == ["y1", "y2", "theta", *ERRORS, *FORCES]
    assert np.all(np.linalg.eigvals(sys.A).real < 0)


@pytest.mark.parametrize("regime", ["stiction", "sliding"])
def test_reference_to_position_equals_python_control_feedback_of_plant_and_controller(setup, regime):
    st, ctrl = setup
    md = ctrl.regime(regime)
    P = linear_model(st, regime).to_statespace()
    C = control.append(*[to_control(c) for c in ctrl.controllers])
    K = md.force_transform * C * md.U_inv
    T_ref = control.feedback(P * K, np.eye(3))  # r -> q_r
    S_force = control.feedback(P, K)  # d -> q_r
    sys = closed_loop(st, ctrl, regime)
    for i, out in enumerate(("y1", "y2", "theta")):
        for j, (r, d) in enumerate(zip(REFERENCES, DISTURBANCES)):
            ref = np.array([T_ref(2j * np.pi * x)[i, j] for x in F])
            np.testing.assert_allclose(_resp(sys, out, r, F), ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
            ref_d = np.array([S_force(2j * np.pi * x)[i, j] for x in F])
            np.testing.assert_allclose(_resp(sys, out, d, F), ref_d, rtol=1e-7, atol=1e-9 * np.abs(ref_d).max())
    e = _resp(sys, "e_y1", "r_y1", F)
    np.testing.assert_allclose(e, 1.0 - _resp(sys, "y1", "r_y1", F), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(_resp(sys, "e_y1", "n_y1", F), -e, rtol=1e-9, atol=1e-12)


def test_channel_sensitivities_equal_python_control_feedback_of_the_decoupled_channel(setup):
    st, ctrl = setup
    sens = sensitivities(st, ctrl, "stiction", f_hz=F)
    md = ctrl.stiction
    for i, ch in enumerate(sens.channels):
        G = control.tf([1.0], [1.0, md.D_prime[i, i], md.omega2[i]])
        L = to_control(ctrl.controllers[i]) * G
        S, T = control.feedback(1, L), control.feedback(L, 1)
        np.testing.assert_allclose(sens.S[i], [S(2j * np.pi * x) for x in F], rtol=1e-7)
        np.testing.assert_allclose(sens.T[i], [T(2j * np.pi * x) for x in F], rtol=1e-7)
        systems = sens.systems()[ch]
        np.testing.assert_allclose([systems["S"](2j * np.pi * x) for x in F], sens.S[i], rtol=1e-7)
        np.testing.assert_allclose(sens.S[i] + sens.T[i], 1.0, rtol=1e-12)


def test_peaks_are_the_maxima_and_ms_is_the_inverse_modulus_margin(setup):
    st, ctrl = setup
    sens = sensitivities(st, ctrl, "sliding")
    for i, ch in enumerate(sens.channels):
        p = sens.peaks[ch]
        assert p["Ms"] == pytest.approx(1.0 / p["modulus_margin"])
        assert p["Ms"] >= np.abs(sens.S[i]).max() * (1 - 1e-9)
        assert p["Mt"] >= np.abs(sens.T[i]).max() * (1 - 1e-9)
        assert p["Mt"] == pytest.approx(np.abs(sens.T[i]).max(), rel=1e-3)
        assert 40.0 < p["Ms_hz"] < 300.0
    fig = sens.plot()
    assert len(fig.axes) == 4
    assert set(sens.to_json()["yaw"]) == {"Ms", "Ms_hz", "Mt", "Mt_hz", "crossover_hz", "phase_margin_deg",
                                          "modulus_margin"}


def test_unknown_regime_is_refused(setup):
    st, ctrl = setup
    with pytest.raises(StageConfigError, match="regime"):
        closed_loop(st, ctrl, "presliding")
