"""Planar yaw model of an offset-driven platform on LM-guide blocks ([Cho2022]).

The platform is a rigid body moving in the plane with three degrees of
freedom: travel ``x`` along the rails, lateral displacement ``y`` and yaw
``theta``. Each block is a lateral spring ``k_n`` and damper ``c_n`` to its
rail; friction acts at the blocks; the drive force acts along the drive line
``y = d``. Two formulations share one compiled right-hand side:

``newton-euler`` (default)
    Small-angle Newton-Euler equations of the rigid body, written for the
    generalised coordinates ``q = (X, Y, theta)`` of the geometric centre O
    with the full (constant) mass matrix, which is the same as taking moments
    about the centre of mass with the inertial (d'Alembert) terms::

        M q'' = Q(q, q', t)
        M = [[m, 0, m y_c], [0, m, -m x_c], [m y_c, -m x_c, I_c + m (x_c^2 + y_c^2)]]

    A force ``(F_x, F_y)`` acting at the body point ``(x_b, y_b)`` contributes
    ``Q = (F_x, F_y, y_b F_x - x_b F_y)``. The yaw sign follows [Cho2022]:
    ``theta > 0`` when a drive force in +x acting above the centre of mass
    (``d > y_c``) turns the platform, so a body point moves by
    ``(dx, dy) = (theta * y_b, -theta * x_b)``.

    - block n: ``F_y = -k_n (Y - theta x_n - e_n) - c_n (Y' - theta' x_n)``, with
      ``e_n`` the lateral offset of its rail (parallelism error, [Cho2022] Fig. 15);
    - friction at block n: ``F_x = -mu N_n sat(X'/v_s)`` with the normal load
      ``N_n = W_n + |F_y,n|`` (vertical share of the weight plus the lateral
      reaction, as in [Cho2022] Eq. (10)), regularised Coulomb below ``v_s``;
    - drive: ``F_x = F(t)`` on the line ``y = d``.

``cho2022``
    [Cho2022] Eq. (10) with Eqs. (2)-(9) as printed, generalised to blocks at
    ``(x_n, y_n)`` (exact for the paper's four corner blocks): the pole
    ``(x_p, y_p)`` is the state, ``x_p`` is the travel and enters the lever
    arms of Eqs. (3)-(4), ``y_p(0)`` is the centre of stiffness (Eq. 16), the
    rotational inertia is Eq. (2) about the pole, and the time derivative of
    Eq. (6) replaces the misprinted Eq. (7). See ``docs/lmstage.md``.

All functions here take SI floats, a parameter row ``p`` and its flags ``f`` (a
record of :data:`stagelab.lmstage.pack.FLAGS`), built by :func:`stagelab.lmstage.pack.pack`.
"""

from __future__ import annotations

import math

from typing import NamedTuple

from stagelab import _numba_cache  # noqa: F401,I001  (kernel cache location, numba's settings: before numba)

import numba as nb
from numba.core import types
from numba.extending import overload

from stagelab.lmstage.pack import (
    B_C, B_E, B_K, B_SIZE, B_W, B_X, B_Y, CHO2022, NEWTON_EULER, P_BLK0, P_D, P_G, P_IC, P_M, P_MINV, P_MU, P_PAW,
    P_TACC, P_TCRUISE, P_TDEC, P_VS, P_WB, P_XC, P_YC, P_ZETA, P_ACC,
)

__all__ = ["N_STATE", "FORMS", "NewtonEulerForm", "Cho2022Form", "form_rhs", "rhs", "reference", "drive_force"]

#: State vector: (x, x', y, y', theta, theta') [m, m/s, m, m/s, rad, rad/s].
N_STATE = 6
#: numba options of the overloads' implementations: called by compiled code only, so neither the
#: Python nor the C-callable wrapper is compiled for them.
_CALLEE_JIT = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@nb.njit(cache=True, no_cfunc_wrapper=True)
def reference(p, t):
    """Trapezoidal reference (acceleration, velocity, position) at time ``t`` [s].

    [Cho2022] Section 3.1.1 (1 g for 0.1 s); the same profile as
    :class:`stagelab.physics.profiles.Trapezoidal`. Acceleration ``ACC`` for ``TACC``, cruise for ``TCRUISE``, deceleration
    ``-ACC*TACC/TDEC`` for ``TDEC`` (back to rest), then dwell.

    Returns
    -------
    (a, v, x) : tuple of float
        [m/s^2, m/s, m]
    """
    a0 = p[P_ACC]
    ta = p[P_TACC]
    tc = p[P_TCRUISE]
    td = p[P_TDEC]
    vmax = a0 * ta
    xa = 0.5 * a0 * ta * ta
    if t < 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return a0, a0 * t, 0.5 * a0 * t * t
    t1 = t - ta
    if t1 < tc:
        return 0.0, vmax, xa + vmax * t1
    xc = xa + vmax * tc
    t2 = t1 - tc
    if td > 0.0 and t2 < td:
        ad = vmax / td
        return -ad, vmax - ad * t2, xc + vmax * t2 - 0.5 * ad * t2 * t2
    return 0.0, 0.0, xc + 0.5 * vmax * td


@nb.njit(cache=True, inline="always")  # compiled into each right-hand side
def drive_force(p, f, t, a_ref, x_meas, v_meas):
    """Drive force [N]: open loop ``m a_ref`` ([Cho2022]) or a position servo.

    The servo is acceleration feed-forward plus PD feedback placed at the
    bandwidth ``WB`` with damping ``ZETA``:
    ``F = m (a_ref + WB^2 (x_ref - x) + 2 ZETA WB (v_ref - x'))``.
    """
    m = p[P_M]
    if not f.servo:
        return m * a_ref
    _, v_ref, x_ref = reference(p, t)
    wb = p[P_WB]
    return m * (a_ref + wb * wb * (x_ref - x_meas) + 2.0 * p[P_ZETA] * wb * (v_ref - v_meas))


@nb.njit(cache=True, inline="always")  # compiled into each caller
def _sat(u):
    if u > 1.0:
        return 1.0
    if u < -1.0:
        return -1.0
    return u


@nb.njit(cache=True, inline="always")  # compiled into each caller
def _sgn(u):
    return 1.0 if u >= 0.0 else -1.0


def _rhs_newton_euler(form, p, f, t, z, a_ref, out):
    """Small-angle Newton-Euler equations, ``out = z'`` (SI; module docstring, docs/lmstage.md).

    Compiled as the :func:`form_rhs` of :class:`NewtonEulerForm` (``form``)
    into the kernel that calls it.

    [Cho2022] Eq. (1) with the moments taken about the centre of mass (the
    d'Alembert moment m a (y_c - y) that the paper's Eq. (10) leaves out), the
    block reactions of Eq. (8) on the true lever arms, and the friction normal
    loads of Eq. (10) (weight share plus |R_n|).
    """
    X, vX, Y, vY, th, om = z[0], z[1], z[2], z[3], z[4], z[5]
    mu = p[P_MU]
    F = drive_force(p, f, t, a_ref, X + th * p[P_D], vX + om * p[P_D])
    fric = _sat(vX / p[P_VS])
    Qx = F
    Qy = 0.0
    Qt = F * p[P_D]
    latfric = 1.0 if f.lateral_friction else 0.0
    for n in range(f.n_blocks):
        b = P_BLK0 + B_SIZE * n
        xn = p[b + B_X]
        yn = p[b + B_Y]
        fy = -p[b + B_K] * (Y - th * xn - p[b + B_E]) - p[b + B_C] * (vY - om * xn)
        normal = p[b + B_W] + latfric * abs(fy)
        fx = -mu * normal * fric
        Qx += fx
        Qy += fy
        Qt += yn * fx - xn * fy
    mi = P_MINV
    out[0] = vX
    out[1] = p[mi + 0] * Qx + p[mi + 1] * Qy + p[mi + 2] * Qt
    out[2] = vY
    out[3] = p[mi + 3] * Qx + p[mi + 4] * Qy + p[mi + 5] * Qt
    out[4] = om
    out[5] = p[mi + 6] * Qx + p[mi + 7] * Qy + p[mi + 8] * Qt


def _rhs_cho2022(form, p, f, t, z, a_ref, out):
    """[Cho2022] Eq. (10) with Eqs. (2)-(8) as printed (true derivative for Eq. (7)); the :func:`form_rhs` of :class:`Cho2022Form`."""
    xp, vx, yp, vy, th, om = z[0], z[1], z[2], z[3], z[4], z[5]
    m = p[P_M]
    mu = p[P_MU]
    g = p[P_G]
    F = drive_force(p, f, t, a_ref, xp, vx)
    xl = 1.0 if f.travel_in_lever_arms else 0.0  # travel x_p in the lever arms of Eqs. (3)-(4) (the literal reading)
    lat = 1.0 if f.lateral_mu_mg else 0.0  # the printed lateral -mu m g of Eq. (10), sum F_y
    ch = math.cos(0.5 * th)
    sh = math.sin(0.5 * th)
    sumR = 0.0
    fy = 0.0
    mom = F * (p[P_D] - yp)  # Eq. (10), moment of the drive about the pole
    for n in range(f.n_blocks):
        b = P_BLK0 + B_SIZE * n
        xn = p[b + B_X]
        yn = p[b + B_Y]
        sx = _sgn(xn)
        sy = _sgn(yn)
        sg = sx * sy
        # Eqs. (3)-(4): s_n cos(tau_n) = A, s_n sin(tau_n) = B
        A = sx * (xn - xl * xp)
        B = sy * (yn - yp)
        Ad = -sx * vx * xl
        Bd = -sy * vy
        # Eqs. (5)-(6): delta_ny = s_n theta sin(rho_n), rho_n = pi/2 - tau_n + sg theta/2
        lever = A * ch + sg * B * sh
        delta = th * lever
        # time derivative of Eq. (6) (Eq. (7) as printed is not its derivative)
        ddelta = om * lever + th * (Ad * ch + sg * Bd * sh) + th * 0.5 * om * (-A * sh + sg * B * ch)
        extra = sx * p[b + B_K] * p[b + B_E]  # rail offset force k_n e_n ([Cho2022] Fig. 15)
        R = p[b + B_K] * delta + p[b + B_C] * ddelta  # Eq. (8)
        sumR += R + extra
        fy += sx * (R + extra)
        arm = A + mu * sy * B  # Eq. (10) lever arms, with friction mu R_n
        mom -= arm * R
        if not f.pa_arm:
            mom -= arm * extra
        else:
            mom -= p[P_PAW] * extra
    # Eq. (2): inertia about the pole
    r2 = (xp - p[P_XC]) ** 2 + (yp - p[P_YC]) ** 2
    inertia = p[P_IC] + m * r2  # I_c (the plate integral) + m |pole - CM|^2
    out[0] = vx
    out[1] = (F - mu * m * g - mu * sumR) / m  # Eq. (10), sum F_x
    out[2] = vy
    out[3] = (fy - lat * mu * m * g) / m  # Eq. (10), sum F_y (printed -mu m g kept)
    out[4] = om
    out[5] = mom / inertia  # Eq. (10), sum M


class NewtonEulerForm(NamedTuple):
    """Compile-time marker of the ``newton-euler`` formulation (the ``form`` argument of :func:`form_rhs`)."""


class Cho2022Form(NamedTuple):
    """Compile-time marker of the ``cho2022`` formulation (the ``form`` argument of :func:`form_rhs`)."""


#: The marker of each formulation code of :mod:`stagelab.lmstage.pack`.
FORMS = {NEWTON_EULER: NewtonEulerForm(), CHO2022: Cho2022Form()}


def form_rhs(form, p, f, t, z, a_ref, out):
    """Right-hand side of the formulation that the type of ``form`` selects (:func:`_form_rhs_impl`)."""


@overload(form_rhs, jit_options=_CALLEE_JIT)
def _form_rhs_impl(form, p, f, t, z, a_ref, out):
    """The right-hand side of ``form`` (an instance of :data:`FORMS`), chosen when the caller is compiled.

    The kernels take the formulation as a compile-time marker, so that a batch
    of one formulation compiles only its equations of motion; a batch of
    designs is split by formulation before it reaches them. The equations are
    the implementation itself (no wrapper compiled between them and the kernel).
    """
    if isinstance(form, types.BaseNamedTuple) and form.instance_class is Cho2022Form:
        return _rhs_cho2022
    return _rhs_newton_euler


@nb.njit(cache=True, no_cfunc_wrapper=True)
def rhs(p, f, t, z, a_ref, out):
    """Right-hand side ``z' = f(t, z)`` of the row's formulation (the entry point for Python callers).

    Parameters
    ----------
    p : ndarray, shape (P.SIZE,)
        Parameter row [SI].
    f : record of FLAGS
        Integer and boolean options of the row (:mod:`stagelab.lmstage.pack`).
    t : float
        Time [s].
    z : ndarray, shape (6,)
        State (x, x', y, y', theta, theta') [m, m/s, m, m/s, rad, rad/s].
    a_ref : float
        Reference acceleration of the current profile segment [m/s^2].
    out : ndarray, shape (6,)
        Written with the time derivative of ``z``.
    """
    if f.formulation == NEWTON_EULER:
        form_rhs(NewtonEulerForm(), p, f, t, z, a_ref, out)
    else:
        form_rhs(Cho2022Form(), p, f, t, z, a_ref, out)
