"""Modal decoupling of [Pechgraber2025] Eqs. (26)-(28) on the bundled stage."""


import numpy as np
import pytest

from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.control.modal import MODE_NAMES, CrossFade, blend_check, gamma, modal_decoupling
from stagelab.errors import StageConfigError


@pytest.fixture(scope="module")
def models():
    return {r: linear_model("pechgraber2025", r) for r in ("stiction", "sliding")}


@pytest.fixture(scope="module")
def modal(models):
    return {r: modal_decoupling(m) for r, m in models.items()}


@pytest.mark.parametrize("regime", ["stiction", "sliding"])
def test_mass_normalised_and_stiffness_diagonal(models, modal, regime):
    m, md = models[regime], modal[regime]
    U = md.U
    assert np.allclose(U.T @ m.M @ U, np.eye(3), atol=1e-12)  # Eq. (27): M_dec = I
    Kd = U.T @ m.K @ U
    off = Kd - np.diag(np.diag(Kd))
    assert np.max(np.abs(off)) < 1e-9 * np.max(np.abs(Kd))
    assert np.allclose(np.diag(Kd), md.omega2, rtol=1e-12, atol=1e-9)
    # independent of the eigh call: the modal frequencies are the eigenvalues of M^-1 K
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(m.M, m.K)).real)
    assert np.allclose(np.sort(md.omega2), lam, rtol=1e-9, atol=1e-6)
    assert np.allclose(md.U_inv @ U, np.eye(3), atol=1e-12)
    # force transform inverts the input map of Eq. (27): U^T W_r (W_r^-1 U^-T) = I
    assert np.allclose(U.T @ m.W @ md.force_transform, np.eye(3), atol=1e-12)


def test_damping_is_not_decoupled_and_the_residual_is_reported(models, modal):
    m = models["stiction"]
    # the Caughey condition D M^-1 K = K M^-1 D (Eq. (26) text) fails for Table 1's parameters
    Mi = np.linalg.inv(m.M)
    lhs, rhs = m.D @ Mi @ m.K, m.K @ Mi @ m.D
    assert np.max(np.abs(lhs - rhs)) > 1e-3 * np.max(np.abs(lhs))
    for md in modal.values():
        assert md.max_residual_coupling > 0.05
        # invariant of the congruence (U U^T = M^-1): trace D' = trace(M^-1 D)
        m = models[md.regime]
        assert np.trace(md.D_prime) == pytest.approx(np.trace(np.linalg.solve(m.M, m.D)), rel=1e-10)


def test_modes_named_by_shape_with_aligned_signs(modal):
    for md in modal.values():
        assert md.names == MODE_NAMES
        U = md.U
        yaw, pitch, trans = U[:, 0], U[:, 1], U[:, 2]
        assert yaw[0] > 0 > yaw[1]  # y1 - y2: rotation about z
        assert abs(yaw[2]) < 0.1 * abs(yaw[0])
        assert trans[0] > 0 and trans[1] > 0  # y1 + y2
        assert pitch[2] > 0  # theta
        assert np.all(md.shape_match > 0.6)
    # the sliding translation has no spring (k1 vanishes, Sec. 5.3)
    assert abs(modal["sliding"].omega2[2]) < 1e-6
    assert modal["stiction"].frequencies_hz[2] > 10.0


def test_decoupled_channels_match_second_order_diagonal(modal):
    f = np.geomspace(1, 1000, 50)
    for md in modal.values():
        G = md.plant_matrix(f)
        for i in range(3):
            s = 2j * np.pi * f
            ref = 1 / (s**2 + md.D_prime[i, i] * s + md.omega2[i])
            assert np.allclose(md.channel_response(i, f), ref, rtol=1e-14)
            # the full coupled plant approaches the diagonal one above the resonances (coupling via D' only)
            hi = f > 200
            assert np.allclose(G[hi, i, i], ref[hi], rtol=0.02)
        # and the coupled plant is the physical plant: G = U^-1 (M s^2 + D s + K)^-1 W U^-T U^T ...
    md = modal["stiction"]
    m = linear_model("pechgraber2025", "stiction")
    s = 2j * np.pi * 50.0
    Gq = np.linalg.inv(m.M * s**2 + m.D * s + m.K) @ m.W  # q_r per actuator force
    Gnu = md.U_inv @ Gq @ md.force_transform
    assert np.allclose(Gnu, md.plant_matrix([50.0])[0], rtol=1e-10, atol=1e-14)


def test_gamma_is_minimum_jerk():
    t = np.linspace(0, 1, 11)
    g = gamma(t, 1.0)
    assert g[0] == 0 and g[-1] == 1 and g[5] == pytest.approx(0.5)
    assert np.all(np.diff(g) >= 0)
    h = 1e-5
    for t0 in (0.0, 1.0):  # zero velocity and acceleration at both ends
        d1 = (gamma(t0 + h, 1.0) - gamma(t0 - h, 1.0)) / (2 * h)
        assert abs(d1) < 1e-6
    cf = CrossFade(T=0.2)
    assert cf.weight_sliding(0.2) == 1.0 and cf.weight_sliding(0.2, "to_stiction") == 0.0
    with pytest.raises(StageConfigError, match="received"):
        CrossFade(T=0.0)


def test_blend_stays_invertible_and_a_flipped_sign_would_not(modal):
    chk = blend_check(modal["stiction"], modal["sliding"])
    assert chk.invertible
    assert chk.min_sv_measurement > 0.5 * min(chk.endpoint_sv_measurement)
    # modes paired by name between the regimes have aligned signs (positive M-cosine); yaw is the same shape,
    # pitch and translation mix (the stiction translation carries theta through z_g, the sliding one is pure y)
    assert all(c > 0.5 for c in chk.pair_cosines) and chk.pair_cosines[0] > 0.99
    # independent brute-force minimum of the smallest singular value over the blend
    g = np.linspace(0, 1, 2001)
    A0, A1 = modal["stiction"].U_inv, modal["sliding"].U_inv
    brute = min(np.linalg.svd((1 - x) * A0 + x * A1, compute_uv=False)[-1] for x in g)
    assert chk.min_sv_measurement == pytest.approx(brute, rel=1e-6)
    assert chk.min_sv_measurement <= brute
    # flipping the sign of one sliding mode makes the blend pass close to singular
    from dataclasses import replace

    sl = modal["sliding"]
    U = sl.U.copy()
    U[:, 2] *= -1
    bad = blend_check(modal["stiction"], replace(sl, U=U))
    assert bad.min_sv_measurement < 0.2 * chk.min_sv_measurement
