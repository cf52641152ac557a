"""Nonlinear 5-coordinate model of the dual-stage platform, [Pechgraber2025] Eq. (21).

    M(q) q'' + C(q, q') q' + N(q, q') = W(q) f,   N = dU/dq + D_full q'

with q = [y1, yc1, y2, yc2, theta] [m, m, m, m, rad] (Eq. (2)) and
f = [F_a, F_b, F_c, F_r1, F_r2] [N] (actuator forces, cart friction forces;
the friction acts on the carts, see docs/errata.md). The numeric code is
generated from the SymPy derivation in :mod:`stagelab.dualstage.model.derive`
(committed as :mod:`stagelab.dualstage.model._generated`); nothing here imports SymPy.

Every function takes ``p`` as a :class:`~stagelab.dualstage.params.DualStage`
or as the parameter vector of :meth:`DualStage.param_vector` (order
:data:`PARAM_NAMES`). For compiled (numba) use see :mod:`stagelab.dualstage.model.kernels`.
"""

from __future__ import annotations

from typing import Callable

import math

import numpy as np

from stagelab.dualstage.model import _generated as _g
from stagelab.dualstage.model._generated import COORD_NAMES, INPUT_NAMES, PARAM_NAMES

__all__ = [
    "PARAM_NAMES",
    "COORD_NAMES",
    "INPUT_NAMES",
    "as_vector",
    "mass_matrix",
    "coriolis_vector",
    "potential_gradient",
    "damping_matrix",
    "input_matrix",
    "nonlinear_forces",
    "generalized_forces",
    "rhs",
    "state_derivative",
    "ode",
    "energy",
    "gravity_preload",
    "point_y",
    "interferometer_readings",
]


def as_vector(p) -> np.ndarray:
    """Parameter vector (order :data:`PARAM_NAMES`) of a ``DualStage`` or an array."""
    if hasattr(p, "param_vector"):
        return p.param_vector()
    v = np.asarray(p)
    if v.shape != (len(PARAM_NAMES),):
        raise ValueError(f"parameter vector has shape {v.shape}, expected ({len(PARAM_NAMES)},) in the order {PARAM_NAMES}")
    return v


def _dtype(*arrays) -> np.dtype:
    return np.result_type(float, *[np.asarray(a).dtype for a in arrays])


def mass_matrix(p, q) -> np.ndarray:
    """Mass matrix M(q), [Pechgraber2025] Eq. (21) (from Eqs. (7)-(12)).

    Parameters
    ----------
    p : DualStage or ndarray
        Parameters.
    q : array_like, shape (5,)
        Coordinates [y1, yc1, y2, yc2, theta] [m, m, m, m, rad].

    Returns
    -------
    ndarray, shape (5, 5)
        Symmetric positive definite [kg, kg m, kg m^2].
    """
    v = as_vector(p)
    q = np.asarray(q)
    return _g.mass_matrix(v, q, np.zeros((5, 5), dtype=_dtype(v, q)))


def coriolis_vector(p, q, qd) -> np.ndarray:
    """Coriolis and centrifugal forces C(q, q') q', [Pechgraber2025] Eq. (21) [N, N m]."""
    v = as_vector(p)
    q, qd = np.asarray(q), np.asarray(qd)
    return _g.coriolis_vector(v, q, qd, np.zeros(5, dtype=_dtype(v, q, qd)))


def potential_gradient(p, q) -> np.ndarray:
    """Gravity and flexure forces dU/dq, [Pechgraber2025] Eq. (13) ("/R" read as "/B") [N, N m]."""
    v = as_vector(p)
    q = np.asarray(q)
    return _g.potential_gradient(v, q, np.zeros(5, dtype=_dtype(v, q)))


def damping_matrix(p) -> np.ndarray:
    """Flexure damping matrix D_full, f_d = -D_full q', [Pechgraber2025] Eq. (20) [N s/m, N m s/rad]."""
    v = as_vector(p)
    return _g.damping_matrix(v, np.zeros((5, 5), dtype=_dtype(v)))


def input_matrix(p, q) -> np.ndarray:
    """Input matrix W(q), [Pechgraber2025] Eqs. (15)-(17), (21).

    Columns: F_a, F_b, F_c (world-y forces at the body points of Eq. (16)) and
    F_r1, F_r2 (cart friction, acting on yc1, yc2 with the sign of Eq. (15)).
    """
    v = as_vector(p)
    q = np.asarray(q)
    return _g.input_matrix(v, q, np.zeros((5, 5), dtype=_dtype(v, q)))


def nonlinear_forces(p, q, qd) -> np.ndarray:
    """C(q, q') q' + N(q, q') of [Pechgraber2025] Eq. (21), N = dU/dq + D_full q' [N, N m]."""
    qd = np.asarray(qd)
    return coriolis_vector(p, q, qd) + potential_gradient(p, q) + damping_matrix(p) @ qd


def generalized_forces(p, q, f_act, f_fric=(0.0, 0.0)) -> np.ndarray:
    """W(q) f, [Pechgraber2025] Eq. (21), f = [F_a, F_b, F_c, F_r1, F_r2] [N]."""
    f = np.concatenate([np.asarray(f_act, dtype=float).reshape(3), np.asarray(f_fric, dtype=float).reshape(2)])
    return input_matrix(p, q) @ f


def rhs(p, q, qd, f_act, f_fric=(0.0, 0.0)) -> np.ndarray:
    """Accelerations q'' of [Pechgraber2025] Eq. (21).

    q'' = M(q)^-1 (W(q) f - C(q, q') q' - N(q, q')).

    Parameters
    ----------
    p : DualStage or ndarray
        Parameters.
    q, qd : array_like, shape (5,)
        Coordinates [m, rad] and rates [m/s, rad/s].
    f_act : array_like, shape (3,)
        Actuator forces F_a, F_b, F_c [N].
    f_fric : array_like, shape (2,)
        Cart friction forces F_r1, F_r2 [N] (positive along +v, applied as -F_r, Eq. (15)).

    Returns
    -------
    ndarray, shape (5,)
        q'' [m/s^2, rad/s^2].
    """
    return np.linalg.solve(mass_matrix(p, q), generalized_forces(p, q, f_act, f_fric) - nonlinear_forces(p, q, qd))


def state_derivative(x, p, f_act, f_fric=(0.0, 0.0)) -> np.ndarray:
    """x' for the state x = [q, q'] (10,) of Eq. (21)."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x[5:], rhs(p, x[:5], x[5:], f_act, f_fric)])


def ode(p, f_act: Callable | tuple = (0.0, 0.0, 0.0), f_fric: Callable | tuple = (0.0, 0.0)) -> Callable:
    """Right-hand side ``fun(t, x)`` for :func:`scipy.integrate.solve_ivp`.

    ``f_act`` and ``f_fric`` are constants or functions ``f(t, x)`` [N].
    """
    v = as_vector(p)
    fa = f_act if callable(f_act) else (lambda t, x, c=np.asarray(f_act, float): c)
    ff = f_fric if callable(f_fric) else (lambda t, x, c=np.asarray(f_fric, float): c)

    def fun(t, x):
        return state_derivative(x, v, fa(t, x), ff(t, x))

    return fun


def energy(p, q, qd) -> tuple[float, float]:
    """Kinetic and potential energy (T, U) [J], [Pechgraber2025] Eqs. (10)-(13); U = 0 at q = 0."""
    v = as_vector(p)
    return float(_g.kinetic_energy(v, np.asarray(q, float), np.asarray(qd, float))), float(
        _g.potential_energy(v, np.asarray(q, float)))


def gravity_preload(p) -> tuple[np.ndarray, float]:
    """Actuator forces holding the platform at q = 0 against gravity.

    At rest dU/dq = [0, 0, 0, 0, m_p g y_g] (the centre of mass is off the
    theta axis by y_g), so q = 0 is an equilibrium only with constant actuator
    forces f0 solving W_r f0 = [0, 0, m_p g y_g] ([Pechgraber2025] Eqs. (13), (24)).

    Returns
    -------
    f0 : ndarray, shape (3,)
        F_a, F_b, F_c [N].
    torque : float
        Gravity torque on theta at rest, m_p g y_g [N m].
    """
    v = as_vector(p)
    z = np.zeros(5)
    dU = potential_gradient(v, z)
    W = input_matrix(v, z)
    idx = [0, 2, 4]
    f0 = np.linalg.solve(W[np.ix_(idx, [0, 1, 2])], dU[idx])
    return f0, float(dU[4])


def point_y(B: float, y1: float, y2: float, theta: float, x: float, y: float, z: float) -> float:
    """World y of the body point (x, y, z) [m], [Pechgraber2025] Eq. (5).

    y^0 = (y1 + y2)/2 + cos(theta) (sin(psi) x + cos(psi) y) - sin(theta) z,
    psi = (y1 - y2)/B. Plain scalar Python: ``numba.njit`` compiles it as it is.
    """
    psi = (y1 - y2) / B
    return 0.5 * (y1 + y2) + math.cos(theta) * (math.sin(psi) * x + math.cos(psi) * y) - math.sin(theta) * z


def interferometer_readings(stage, q) -> np.ndarray:
    """Displacements seen by the three interferometer beams [m] (nonlinear, zero at q = 0).

    Beam positions from :meth:`DualStage.interferometer_beams` (layout assumed;
    the paper gives only B_ifm and H_ifm). To first order this is
    ``stage.interferometer_matrix() @ q[[0, 2, 4]]``.
    """
    q = np.asarray(q, dtype=float)
    out = np.empty(3)
    for i, (x, z) in enumerate(stage.interferometer_beams()):
        out[i] = point_y(stage.B, q[0], q[2], q[4], x, 0.0, z)
    return out
