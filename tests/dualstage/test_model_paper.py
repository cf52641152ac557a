"""Derived [Pechgraber2025] Eqs. (23)-(25) against the printed matrices, entry by entry.

Where the print (as transcribed) is right the derived entry must equal it to
round-off; where it is wrong the test asserts the *disagreement* and the
derived expression (recorded in docs/errata.md), so a change in either shows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stagelab.dualstage import linear_model, paper_matrices

RTOL = 1e-12


@pytest.fixture(scope="module")
def printed(stage):
    return paper_matrices(stage)


@pytest.fixture(scope="module")
def st(stage):
    return linear_model(stage, "stiction")


@pytest.fixture(scope="module")
def sl(stage):
    return linear_model(stage, "sliding")


def test_pechgraber2025_eq23_m1(st, printed):
    M, P = st.M, printed["M_r"]
    assert M[0, 0] == pytest.approx(P[0, 0], rel=RTOL)
    assert M[2, 0] == pytest.approx(P[2, 0], rel=RTOL)


def test_pechgraber2025_eq23_m1_entry2_sign_erratum(stage, st, printed):
    # printed: (-m_p (B^2 - 4x_g^2 - 4y_g^2) - 4 J_zz) / (4 B^2); derived: (+m_p (...) - 4 J_zz) / (4 B^2)
    s = stage
    derived = (s.m_p * (s.B**2 - 4 * s.x_g**2 - 4 * s.y_g**2) - 4 * s.J_zz) / (4 * s.B**2)
    assert st.M[1, 0] == pytest.approx(derived, rel=RTOL)
    assert not math.isclose(st.M[1, 0], printed["M_r"][1, 0], rel_tol=0.1)


def test_pechgraber2025_eq23_m2(st, printed):
    assert st.M[0, 1] == pytest.approx(printed["M_r"][0, 1], rel=RTOL)


def test_pechgraber2025_eq23_m2_missing_and_wrong_entries(stage, st, printed):
    s = stage
    assert math.isnan(printed["M_r"][1, 1])  # M22 not printed
    M22 = (s.m_p * (s.B**2 - 4 * s.B * s.x_g + 4 * s.x_g**2 + 4 * s.y_g**2) + 4 * s.J_zz) / (4 * s.B**2)
    assert st.M[1, 1] == pytest.approx(M22, rel=RTOL)
    # m2[2] printed with (B + 2 x_g); derived M23 = -m_p z_g (B - 2 x_g) / (2B)
    M23 = -s.m_p * s.z_g * (s.B - 2 * s.x_g) / (2 * s.B)
    assert st.M[2, 1] == pytest.approx(M23, rel=RTOL)
    assert not math.isclose(st.M[2, 1], printed["M_r"][2, 1], rel_tol=1e-3)


def test_pechgraber2025_eq23_m3(stage, st, printed):
    s = stage
    assert st.M[0, 2] == pytest.approx(printed["M_r"][0, 2], rel=RTOL)
    assert st.M[1, 2] == pytest.approx(printed["M_r"][1, 2], rel=RTOL)
    assert math.isnan(printed["M_r"][2, 2])  # M33 not printed
    assert st.M[2, 2] == pytest.approx(s.J_xx + s.m_p * (s.y_g**2 + s.z_g**2), rel=RTOL)


def test_pechgraber2025_eq25_K_stiction(stage, st, printed):
    s = stage
    P = printed["K_st"]
    K = st.K
    for i, j in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 1)]:
        assert K[i, j] == pytest.approx(P[i, j], rel=RTOL), (i, j)
    # K31 printed -m_p x_g g / B; symmetry and the derivation give +m_p x_g g / B
    assert K[2, 0] == pytest.approx(s.m_p * s.x_g * s.g / s.B, rel=RTOL)
    assert K[2, 0] == pytest.approx(-P[2, 0], rel=RTOL)
    assert math.isnan(P[2, 2])
    assert K[2, 2] == pytest.approx(2 * s.k3 - s.m_p * s.g * s.z_g, rel=RTOL)


def test_pechgraber2025_eq25_K_sliding(stage, sl, printed):
    s = stage
    P = printed["K_sl"]
    K = sl.K
    for i, j in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 2)]:
        assert K[i, j] == pytest.approx(P[i, j], rel=RTOL), (i, j)
    # K22 printed -2 k2/B^2 (sign); derived +2 k2/B^2; third row not printed
    assert K[1, 1] == pytest.approx(2 * s.k2 / s.B**2, rel=RTOL)
    assert K[1, 1] == pytest.approx(-P[1, 1], rel=RTOL)
    assert np.all(np.isnan(P[2]))
    np.testing.assert_allclose(K[2], [s.m_p * s.x_g * s.g / s.B, -s.m_p * s.x_g * s.g / s.B,
                                      2 * s.k3 - s.m_p * s.g * s.z_g], rtol=RTOL)


def test_pechgraber2025_eq25_D_stiction(st, printed):
    # the matrix labelled D^sl with d1 in it is the stiction damping
    np.testing.assert_allclose(st.D, printed["D_st"], rtol=RTOL, atol=0)


def test_pechgraber2025_eq25_D_sliding(stage, sl):
    # not printed; derived: d1 drops out (yc = y) and the viscous cart friction r_v enters
    s = stage
    e = 4 * s.d2 / s.B**2
    rv = s.friction.r_v
    np.testing.assert_allclose(sl.D, [[rv + e, -e, 0], [-e, rv + e, 0], [0, 0, s.d3]], rtol=RTOL)


def test_pechgraber2025_eq24_W(st, sl, printed):
    np.testing.assert_allclose(st.W, printed["W_r"], rtol=RTOL)
    np.testing.assert_allclose(sl.W, printed["W_r"], rtol=RTOL)


def test_pechgraber2025_eq23_mass_same_in_both_regimes(st, sl):
    np.testing.assert_allclose(sl.M, st.M, rtol=RTOL)


def test_sliding_cart_mass_option(stage):
    with_carts = linear_model(stage, "sliding", cart_mass=True)
    without = linear_model(stage, "sliding")
    np.testing.assert_allclose(with_carts.M - without.M, stage.m_c * np.diag([1.0, 1.0, 0.0]), atol=1e-15)
