"""The generated Eq. (21) model against the kinematics of [Pechgraber2025] Eqs. (3)-(20), rebuilt in numpy.

Independent of the SymPy derivation: the pose is typed from the printed
Eq. (5), velocities come from finite differences of positions along q', the
angular velocity from Gamma{R' R^T} (Eqs. (8)-(9)) and the inertia is taken to
the world frame (Eq. (12)). M(q), C(q, q') q', dU/dq and W(q) of the
committed generated code must match at rest and away from it.
"""

from __future__ import annotations

import numpy as np
import pytest

from stagelab.dualstage.model import equations as model

EPS = 1e-6
_P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # Eq. (8)


def _R(s, q):
    """[Pechgraber2025] Eq. (5) as printed (first three rows)."""
    psi, th = (q[0] - q[2]) / s.B, q[4]
    cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(th), np.sin(th)
    return np.array([[cp, -sp, 0.0], [ct * sp, ct * cp, -st], [st * sp, st * cp, ct]])


def _d(q):
    return np.array([0.0, (q[0] + q[2]) / 2, 0.0])


def _point(s, q, r):
    """World position of the body point r, Eq. (4)."""
    return _d(q) + _R(s, q) @ np.asarray(r, float)


def _ddt(f, q, qd):
    """Time derivative of f(q(t)) along q' (central difference, exact to O(EPS^2))."""
    return (f(q + EPS * qd) - f(q - EPS * qd)) / (2 * EPS)


def _kinetic(s, q, qd):
    """Eqs. (7)-(12): T = m_p/2 |r_g'|^2 + 1/2 w^T R J R^T w + m_c/2 (yc1'^2 + yc2'^2)."""
    rg = [s.x_g, s.y_g, s.z_g]
    v = _ddt(lambda x: _point(s, x, rg), q, qd)
    R = _R(s, q)
    S = _ddt(lambda x: _R(s, x), q, qd) @ R.T
    w = np.diag(_P @ S @ _P)                                 # Eq. (9)
    J0 = R @ np.diag([s.J_xx, s.J_yy, s.J_zz]) @ R.T         # Eq. (12)
    return 0.5 * s.m_p * v @ v + 0.5 * w @ J0 @ w + 0.5 * s.m_c * (qd[1] ** 2 + qd[3] ** 2)


def _mass(s, q):
    """M(q) from T by polarisation (T is exactly quadratic in q')."""
    E = np.eye(5)
    t = [_kinetic(s, q, E[i]) for i in range(5)]
    M = np.empty((5, 5))
    for i in range(5):
        for j in range(5):
            M[i, j] = 2 * t[i] if i == j else _kinetic(s, q, E[i] + E[j]) - t[i] - t[j]
    return M


def _potential(s, q):
    """Eq. (13) with "/B": gravity on the platform (the carts' height is constant) and the flexures."""
    zg = _point(s, q, [s.x_g, s.y_g, s.z_g])[2]
    psi = (q[0] - q[2]) / s.B
    return (s.m_p * s.g * zg + 0.5 * s.k1 * (q[0] - q[1]) ** 2 + 0.5 * s.k1 * (q[2] - q[3]) ** 2
            + s.k2 * psi ** 2 + s.k3 * q[4] ** 2)


def _grad(f, q, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(5)])


POINTS = [np.zeros(5), np.array([3e-3, -1e-3, -4e-3, 2e-3, 0.05]), np.array([0.05, 0.01, -0.06, -0.02, 0.3])]


@pytest.mark.parametrize("q", POINTS, ids=["rest", "small", "large"])
def test_mass_matrix_from_kinetic_energy(stage, q):
    want = _mass(stage, q)
    np.testing.assert_allclose(model.mass_matrix(stage, q), want, rtol=1e-8, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("q", POINTS, ids=["rest", "small", "large"])
def test_kinetic_and_potential_energy(stage, q):
    qd = np.array([0.05, -0.02, -0.03, 0.01, 0.4])
    T, U = model.energy(stage, q, qd)
    assert T == pytest.approx(_kinetic(stage, q, qd), rel=1e-8)
    assert U == pytest.approx(_potential(stage, q) - _potential(stage, np.zeros(5)), rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("q", POINTS, ids=["rest", "small", "large"])
def test_potential_gradient(stage, q):
    want = _grad(lambda x: _potential(stage, x), q)
    got = model.potential_gradient(stage, q)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7 * np.abs(want).max())
    if not q.any():
        # at rest only gravity on theta remains: m_p g y_g (the gravity preload)
        np.testing.assert_allclose(got, [0, 0, 0, 0, stage.m_p * stage.g * stage.y_g], atol=1e-12)


@pytest.mark.parametrize("q", POINTS[1:], ids=["small", "large"])
def test_coriolis_from_mass_matrix_derivatives(stage, q):
    """c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) q'_j q'_k from the first-principles M(q)."""
    qd = np.array([0.05, -0.02, -0.03, 0.01, 0.4])
    h = 1e-5
    dM = np.array([(_mass(stage, q + h * e) - _mass(stage, q - h * e)) / (2 * h) for e in np.eye(5)])  # [k, i, j]
    want = np.einsum("kij,j,k->i", dM, qd, qd) - 0.5 * np.einsum("ijk,j,k->i", dM, qd, qd)
    got = model.coriolis_vector(stage, q, qd)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5 * np.abs(want).max())
    assert np.abs(want).max() > 1e-4  # not trivially zero at this point


@pytest.mark.parametrize("q", POINTS, ids=["rest", "small", "large"])
def test_input_matrix_from_attack_points(stage, q):
    """Eqs. (15)-(17): y-forces at the Eq. (16) points; friction -F_r on the carts (yc1, yc2)."""
    s = stage
    pts = ([s.a / 2, -s.d, s.c], [0.0, -s.d, s.b + s.c], [-s.a / 2, -s.d, s.c])
    W = model.input_matrix(s, q)
    for j, r in enumerate(pts):
        np.testing.assert_allclose(W[:, j], _grad(lambda x: _point(s, x, r)[1], q), rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(W[:, 3], [0, -1, 0, 0, 0])
    np.testing.assert_array_equal(W[:, 4], [0, 0, 0, -1, 0])


def test_damping_matrix_eq20(stage):
    """f_d of Eq. (20), evaluated for random rates, equals -D_full q'."""
    s = stage
    e = 4 * s.d2 / s.B ** 2
    rng = np.random.default_rng(3)
    for _ in range(3):
        y1, yc1, y2, yc2, th = rng.normal(size=5)
        fd = [-s.d1 * (y1 - yc1) - e * (y1 - y2), s.d1 * (y1 - yc1), -s.d1 * (y2 - yc2) + e * (y1 - y2),
              s.d1 * (y2 - yc2), -s.d3 * th]
        np.testing.assert_allclose(-model.damping_matrix(s) @ [y1, yc1, y2, yc2, th], fd, rtol=1e-13, atol=1e-13)
