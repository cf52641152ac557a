"""Tests of stagelab.dualstage.sim.metrics on synthetic signals ([Pechgraber2025] Eqs. (34)-(35))."""

import math

import numpy as np
import pytest

from stagelab.dualstage.sim.metrics import (
    PAPER_INSPECTION,
    InspectionArea,
    delta_y_m,
    eps_m,
    eps_m_abs,
    measurement_error,
    relative_step_error,
)
from stagelab.errors import StageConfigError


def test_pure_translation():
    e = eps_m(1e-6, 1e-6, 0.0, 0.0)
    assert float(e) == pytest.approx(1e-6)
    assert float(eps_m(-1e-6, -1e-6, 0.0, 0.0)) == pytest.approx(-1e-6)
    assert float(eps_m_abs(-1e-6, -1e-6, 0.0, 0.0)) == pytest.approx(1e-6)


def test_yaw_abbe_error_over_inspection_width():
    # y1 - y2 = 2 um over B: the edge x = w_i/2 sees (w_i/2) * 2um/B
    B = PAPER_INSPECTION.B
    e = eps_m(1e-6, -1e-6, 0.0, 0.0)
    assert float(e) == pytest.approx(0.3 * 2e-6 / B, rel=1e-9)
    # brute force over x agrees with the closed form of Eq. (35)
    x = np.linspace(-0.3, 0.3, 6001)
    d = delta_y_m(x, 3e-6, -1e-6, 2e-6, 0.5e-6)
    assert float(eps_m(3e-6, -1e-6, 2e-6, 0.5e-6)) == pytest.approx(d.max(), rel=1e-9)
    assert float(eps_m_abs(3e-6, -1e-6, 2e-6, 0.5e-6)) == pytest.approx(np.abs(d).max(), rel=1e-9)


def test_pitch_abbe_error_is_h_i_tan_theta():
    assert float(eps_m(0, 0, 1e-6, 0)) == pytest.approx(0.55 * math.tan(1e-6), rel=1e-12)


def test_signed_max_can_hide_translation_error():
    # translation -2 um, yaw giving +-1.5 um at the edges: printed eps_m = -0.5 um, abs = 3.5 um
    B = PAPER_INSPECTION.B
    dy = 1.5e-6 / 0.3 * B
    e = float(eps_m(-2e-6 + dy / 2, -2e-6 - dy / 2, 0.0, 0.0))
    a = float(eps_m_abs(-2e-6 + dy / 2, -2e-6 - dy / 2, 0.0, 0.0))
    assert e == pytest.approx(-0.5e-6, rel=1e-6)
    assert a == pytest.approx(3.5e-6, rel=1e-6)


def test_measurement_error_rms_of_sinusoid_on_mask():
    t = np.arange(20000) / 1e4
    y = 2e-6 * np.sin(2 * np.pi * 10 * t)
    mask = t >= 1.0
    me = measurement_error(y, y, np.zeros_like(y), np.zeros_like(y), mask)
    assert me.eps_m_rms == pytest.approx(2e-6 / math.sqrt(2), rel=1e-6)
    assert me.peak_abs == pytest.approx(2e-6, rel=1e-4)
    assert me.n_samples == 10000
    with pytest.raises(StageConfigError):
        measurement_error(y, y, y, y, np.zeros_like(y, dtype=bool))


def test_relative_step_error():
    ref = np.zeros((100, 3))
    ref[50:, 0] = 1.0
    nu = ref.copy()
    nu[60, 1] = 0.02
    r = relative_step_error(nu, ref, step_size=1.0)
    assert r.tolist() == pytest.approx([0.0, 0.02, 0.0])
    with pytest.raises(StageConfigError):
        relative_step_error(nu, ref)  # channels 1, 2 have no step


def test_inspection_area_validation():
    with pytest.raises(StageConfigError):
        InspectionArea(w_i=-1.0)
