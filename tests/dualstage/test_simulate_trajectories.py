"""Reference trajectories of the dual-stage simulation ([Pechgraber2025] section 6.3)."""

import numpy as np
import pytest

from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.control.modal import gamma as modal_gamma
from stagelab.errors import StageConfigError


@pytest.mark.parametrize("v", [0.01, 0.1])
def test_traverse_phases_and_continuity(v):
    t = tr.traverse(v)
    t1, t2, t3, t4 = t.info["t_phases"]
    assert t.y_d[0] == 0.0 and t.y_d[-1] == pytest.approx(0.7)
    # acceleration over exactly 10 mm, then constant velocity
    i2 = np.searchsorted(t.t, t2)
    assert t.y_d[i2] == pytest.approx(0.010, abs=v / t.fs)
    assert np.allclose(t.v_d[t.measuring], v)
    # C1: the numerical derivative of y_d is v_d, no jumps
    assert np.max(np.abs(np.gradient(t.y_d, 1 / t.fs) - t.v_d)) < 1e-3 * v
    assert np.max(np.abs(np.diff(t.v_d))) < 1e-3 * v
    assert t2 - t1 == pytest.approx(2 * 0.010 / v)


def test_traverse_10mm_s_has_730000_samples():
    assert tr.traverse(0.01).n == 730_000


def test_crossfade_schedule_follows_eq28():
    t = tr.traverse(0.01)
    t1, _, t3, _ = t.info["t_phases"]
    sel = (t.t >= t1) & (t.t <= t1 + 1.0)
    assert np.allclose(t.gamma[sel], modal_gamma(t.t[sel] - t1, 1.0), atol=1e-12)
    sel = (t.t >= t3) & (t.t <= t3 + 1.0)
    assert np.allclose(t.gamma[sel], 1.0 - modal_gamma(t.t[sel] - t3, 1.0), atol=1e-12)
    assert t.gamma[0] == 0.0 and t.gamma[-1] == 0.0


def test_static_and_steps():
    s = tr.static(1.0, t_settle=0.1)
    assert s.n == 11001 and not np.any(s.q_ref) and s.measuring.sum() == 10001
    U = np.eye(3)
    st = tr.steps(U, np.zeros((3, 3)), np.diag([1.0, 2.0, 3.0]), size=1e-4)
    assert np.max(st.nu_ref, axis=0) == pytest.approx([1e-4] * 3)
    # feed-forward = nu'' + K nu at rest at the plateau
    k = np.argmax(st.nu_ref[:, 1])
    assert st.f_ff_dec[k, 1] == pytest.approx(2.0 * 1e-4, rel=1e-6)


def test_bad_inputs():
    with pytest.raises(StageConfigError):
        tr.traverse(-0.01)
    with pytest.raises(StageConfigError):
        tr.traverse(0.01, stop=0.015)
