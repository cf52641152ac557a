"""A fixed controller on another plant: the nominal loop table on its design plant, coupling on a perturbed one."""

from __future__ import annotations

import numpy as np
import pytest

from stagelab.dualstage import load
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.loops import (FixedController, LoopAnalysis, analyze_loops, closed_loop_poles,
                                              mimo_closed_loop_poles)
from stagelab.dualstage.control.modal import TransformedPlant, transformed_plant
from stagelab.dualstage.control.spec import stage_controller
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError


@pytest.fixture(scope="module")
def nominal():
    st = load()
    return st, build_control(st, stage_controller(st))


def _seen_through(st, md, reg: str) -> TransformedPlant:
    """The design plant seen through its own transforms the long way (``U^-1`` one ulp off, so that
    ``transformed_plant`` does not hand back the plant's own decoupling)."""
    p = transformed_plant(linear_model(st, reg), np.nextafter(md.U_inv, np.inf), md.force_transform)
    assert isinstance(p, TransformedPlant)
    return p


def _values(analysis):
    js = analysis.to_json()
    return {(reg, ch, k): v for reg in ("stiction", "sliding") for ch, m in js[reg].items() for k, v in m.items()}


@pytest.mark.parametrize("discrete", [False, True])
def test_fixed_controller_on_its_design_plant_gives_the_nominal_loop_table(nominal, table1_loops, discrete):
    st, ctrl = nominal
    ref = table1_loops(discrete=discrete)
    fixed = FixedController.of(ctrl, discrete=discrete)
    per_regime = {reg: fixed.analyze(_seen_through(st, ctrl.regime(reg), reg)) for reg in ("stiction", "sliding")}
    got = LoopAnalysis(*({reg: r[k] for reg, r in per_regime.items()} for k in range(3)), discrete, fixed.fs, False)
    a, b = _values(ref), _values(got)
    assert a.keys() == b.keys()
    for k in a:
        assert b[k] == pytest.approx(a[k], rel=1e-11), k
    assert got.mimo_stable == ref.mimo_stable
    assert got.siso_stable == ref.siso_stable


def test_design_plant_seen_through_its_own_transforms_is_the_decoupled_plant(nominal):
    st, ctrl = nominal
    for reg in ("stiction", "sliding"):
        md = ctrl.regime(reg)
        p = _seen_through(st, md, reg)
        np.testing.assert_allclose(p.M_tilde, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(p.D_prime, md.D_prime, rtol=1e-10, atol=1e-12 * np.abs(md.D_prime).max())
        f = np.array([3.0, 80.0, 700.0])
        np.testing.assert_allclose(p.plant_matrix(f), md.plant_matrix(f), rtol=1e-9)


def test_mimo_poles_on_the_design_plant_equal_the_decoupled_mimo_poles(nominal):
    st, ctrl = nominal
    fc = FixedController.of(ctrl)
    A, B, C, _ = _seen_through(st, ctrl.stiction, "stiction").statespace()
    got = np.sort_complex(closed_loop_poles(A, B, C, fc.ss))
    ref = np.sort_complex(mimo_closed_loop_poles(ctrl.stiction, ctrl.controllers))
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-6)


def test_heavier_platform_lowers_the_translation_crossover_without_redecoupling(nominal, table1_loops):
    st, ctrl = nominal
    heavy = st.replace(m_p=st.m_p * 1.44)
    fixed = analyze_loops(build_control(heavy, stage_controller(st)), n=4000).to_json()
    redone = analyze_loops(build_control(heavy, stage_controller(heavy)), n=4000).to_json()
    nom = table1_loops(n=4000).to_json()
    # the fixed controller sees 44 % more modal mass in translation: its crossover drops
    assert fixed["stiction"]["translation"]["crossover_hz"] < 0.95 * nom["stiction"]["translation"]["crossover_hz"]
    # re-decoupling normalises the mass away again (U^T M U = I)
    assert redone["stiction"]["translation"]["crossover_hz"] == pytest.approx(
        nom["stiction"]["translation"]["crossover_hz"], rel=0.02)


def test_transforms_of_the_wrong_shape_are_refused(nominal):
    st, _ = nominal
    with pytest.raises(StageConfigError, match="3 x 3"):
        transformed_plant(linear_model(st, "stiction"), np.eye(2), np.eye(3))


def test_controller_response_equals_the_cascade_response(nominal):
    _, ctrl = nominal
    f = np.geomspace(0.5, 4000.0, 50)
    for fc in (FixedController.of(ctrl), FixedController.of(ctrl, discrete=True)):
        for i, c in enumerate(ctrl.controllers):
            ref = c.frequency_response(f) if fc.fs is None else c.discretize(fc.fs).frequency_response(f)
            np.testing.assert_allclose(fc.channel_response(i, f), ref, rtol=1e-10)
            np.testing.assert_allclose(fc.channel_response(i, f[7:8]), ref[7:8], rtol=1e-10)
