"""Compiled time integrators of the yaw model, batched over designs (numba).

Fixed-step schemes, each run with one step per loop iteration inside a
compiled loop (no Python on the hot path) over a range of designs, without the
GIL, so that :func:`stagelab.lmstage.simulate.run_kernel` shares a batch
between threads. Each scheme and each formulation is a signature of its own
of :func:`integrate_rows`: a run compiles only the integrator and the
equations of motion it uses. The kernels allocate nothing (work arrays come
from the caller) and call the right-hand side at one place per scheme.

``rk4``
    Classical Runge-Kutta of order 4; the accurate default. The step is
    chosen from the fastest mode of the batch while the stage moves
    (``omega dt <= 0.1``) and the profile breakpoints fall on the grid; where
    the regularised stiction at rest is faster still, the steps near
    standstill are split into sub-steps (:func:`_rk4_stiction_step`);
    :func:`stagelab.lmstage.simulate` checks convergence by step halving.
``exact``
    newton-euler with the open-loop drive: the exact discretisation of the
    linear guide dynamics with the friction held over the step
    (:func:`_exact_step`); ``cho2022``: the yaw oscillator solved in closed
    form (:func:`_cho_exact_step`).
``implicit-euler``
    Backward Euler ``z_{k+1} = z_k + dt f(t_{k+1}, z_{k+1})`` solved by Newton
    iterations with a finite-difference Jacobian. With ``dt = 40 us`` this is
    the integrator that reproduces the settling times of [Cho2022] Tables 5
    and 8 (GEKKO's default), see ``docs/errata.md``.

Within a step the reference acceleration is that of the profile segment
containing the step's midpoint, so a step that ends on a breakpoint uses the
left limit (the segment it belongs to).
"""

from __future__ import annotations

import math

from stagelab._numba_cache import compile_estimate  # noqa: I001  (kernel cache location, numba's settings: before numba)

import numba as nb
import numpy as np
from numba.extending import overload

from stagelab.lmstage.model import _CALLEE_JIT, N_STATE, Cho2022Form, _sat, _sgn, form_rhs, reference
from stagelab.lmstage.pack import (
    B_C, B_E, B_K, B_SIZE, B_W, B_X, B_Y, P_ACC, P_BLK0, P_D, P_G, P_IC, P_M, P_MU, P_PAW, P_VS, P_XC, P_YC,
)

__all__ = ["integrate_rows", "rhs_rows"]

#: CPU seconds a first ``stagelab yaw`` spends compiling the kernels of this module and the model (2 cores).
compile_estimate(__name__, 4.0)


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _rk4_step(form, p, f, t, dt, z, a_ref, k, tmp):
    """One classical RK4 step of ``dt`` from ``z`` (in place); returns the least |x'| over its stages and the end.

    -1 is returned once x' has changed sign within the step. ``k`` (shape
    (4, 6)) holds the stage derivatives, ``tmp`` the stage state. The four
    stages share one call of the right-hand side (one copy of it in the
    compiled code).
    """
    v0 = z[1]
    vmin = abs(v0)
    for i in range(N_STATE):
        tmp[i] = z[i]
    h = 0.0
    for s in range(4):
        form_rhs(form, p, f, t + h, tmp, a_ref, k[s])
        if s < 3:  # the next stage's state
            h = dt if s == 2 else 0.5 * dt
            for i in range(N_STATE):
                tmp[i] = z[i] + h * k[s, i]
            v = tmp[1]
        else:
            for i in range(N_STATE):
                z[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
            v = z[1]
        if v * v0 <= 0.0:  # x' has changed sign
            vmin = -1.0
        elif vmin >= 0.0 and abs(v) < vmin:
            vmin = abs(v)
    return vmin


def _rk4_stiction_step(form, p, f, t, dt, z, a_ref, scheme, j, work):
    """RK4 step of ``dt`` with ``n_sub`` sub-steps where the regularised stiction is stiff (the RK4 :func:`_advance`).

    Below the regularisation velocity ``v_s`` the friction ``-mu N sat(x'/v_s)``
    of the newton-euler model is a viscous term of rate ``mu N / (m v_s)``,
    far faster than the guide modes when mu or the lateral (parallelism)
    loads are large. The motion leaves that band within microseconds of the
    start, and re-enters it only where the travel stops (end of the
    deceleration, dwell). A step starting with ``|x'| < v_switch`` (the
    velocity the step could lose, plus ``10 v_s``), or whose RK4 stages reach
    ``|x'| < 2 v_s`` or change the sign of ``x'``, is taken again from its
    start as ``n_sub`` RK4 sub-steps of ``dt / n_sub``; every other step is
    the plain RK4 step (``n_sub = 1``: always). The time grid (records,
    metrics) is that of ``dt``. ``n_sub, v_switch = scheme[0][j], scheme[1][j]``;
    ``work`` as :func:`_advance_impl`.
    """
    n_sub = scheme[0][j]
    v_switch = scheme[1][j]
    k = work  # its rows 0-3 (a slice would be more code to compile)
    tmp = work[4]
    z_start = work[5]
    if n_sub <= 1:
        _rk4_step(form, p, f, t, dt, z, a_ref, k, tmp)
        return
    if abs(z[1]) >= v_switch:
        for i in range(N_STATE):
            z_start[i] = z[i]
        vmin = _rk4_step(form, p, f, t, dt, z, a_ref, k, tmp)
        if vmin >= 2.0 * p[P_VS]:
            return
        for i in range(N_STATE):
            z[i] = z_start[i]
    hs = dt / n_sub
    for s in range(n_sub):
        _rk4_step(form, p, f, t + s * hs, hs, z, a_ref, k, tmp)


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _implicit_euler_step(form, p, f, t, dt, z, a_ref, f0, f1, zn, jac, res):
    """Backward Euler with Newton iterations (finite-difference Jacobian)."""
    t1 = t + dt
    for i in range(N_STATE):
        zn[i] = z[i]
    for it in range(8):
        form_rhs(form, p, f, t1, zn, a_ref, f0)
        for i in range(N_STATE):
            res[i] = zn[i] - z[i] - dt * f0[i]
        if it > 0:
            err = 0.0
            for i in range(N_STATE):
                sc = 1e-12 + 1e-12 * abs(zn[i])
                e = abs(res[i]) / sc
                if e > err:
                    err = e
            if err < 1.0:
                break
        if it == 0:
            # Jacobian of the residual: I - dt df/dz (finite differences, once per step)
            for j in range(N_STATE):
                h = 1e-7 * max(abs(zn[j]), 1e-9)
                old = zn[j]
                zn[j] = old + h
                form_rhs(form, p, f, t1, zn, a_ref, f1)
                zn[j] = old
                for i in range(N_STATE):
                    jac[i, j] = -dt * (f1[i] - f0[i]) / h
                jac[j, j] += 1.0
        delta = np.linalg.solve(jac, res)
        for i in range(N_STATE):
            zn[i] -= delta[i]
    for i in range(N_STATE):
        z[i] = zn[i]


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _friction_inputs(p, f, z):
    """Friction of the newton-euler model: total force [N] and moment about O [N m] ([Cho2022] Eq. (10) normal loads)."""
    mu = p[P_MU]
    fric = _sat(z[1] / p[P_VS])
    fsum = 0.0
    fmom = 0.0
    latfric = 1.0 if f.lateral_friction else 0.0
    for n in range(f.n_blocks):
        b = P_BLK0 + B_SIZE * n
        xn = p[b + B_X]
        fy = -p[b + B_K] * (z[2] - z[4] * xn - p[b + B_E]) - p[b + B_C] * (z[3] - z[5] * xn)
        fx = -mu * (p[b + B_W] + latfric * abs(fy)) * fric
        fsum += fx
        fmom += p[b + B_Y] * fx
    return fsum, fmom


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _affine(phi, gam, z, u0, u1, u2, out):
    for i in range(N_STATE):
        acc = gam[i, 0] * u0 + gam[i, 1] * u1 + gam[i, 2] * u2 + gam[i, 3]
        for j in range(N_STATE):
            acc += phi[i, j] * z[j]
        out[i] = acc


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _exact_step(form, p, f, t, dt, z, a_ref, phi, gam, phih, gamh, n_sub, v_switch, k, tmp):
    """newton-euler, open-loop drive: exact discretisation of the linear part.

    The model is ``z' = A z + B u`` with ``u = (F, f_sum, f_mom, 1)``: drive
    force, friction force and friction moment (the only nonlinear terms) and
    the rail offsets. Over a step ``z_{k+1} = Phi z_k + Gamma u`` with
    ``[[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] dt)``; ``u`` is held at
    its value at the step midpoint (predicted with the half-step matrices),
    which makes the step second order in the friction and exact in the
    stiff, lightly damped guide modes. Near a velocity reversal (friction
    switching) the step is taken with ``n_sub`` RK4 sub-steps of the full model.
    """
    if abs(z[1]) < v_switch:
        hs = dt / n_sub
        for s in range(n_sub):
            _rk4_step(form, p, f, t + s * hs, hs, z, a_ref, k, tmp)
        return
    F = p[P_M] * a_ref
    fs, fm = _friction_inputs(p, f, z)
    _affine(phih, gamh, z, F, fs, fm, tmp)
    fs, fm = _friction_inputs(p, f, tmp)
    _affine(phi, gam, z, F, fs, fm, k[0])
    for i in range(N_STATE):
        z[i] = k[0, i]


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _cho_slow_acc(p, f, x, vx, y, th, om, F):
    """[Cho2022] Eq. (10) sum F_x and sum F_y per mass (small-angle lever arms) at a given pole state."""
    m = p[P_M]
    mu = p[P_MU]
    xl = 1.0 if f.travel_in_lever_arms else 0.0
    lat = 1.0 if f.lateral_mu_mg else 0.0
    sumR = 0.0
    fy = 0.0
    for n in range(f.n_blocks):
        b = P_BLK0 + B_SIZE * n
        sx = _sgn(p[b + B_X])
        A = sx * (p[b + B_X] - xl * x)
        R = p[b + B_K] * th * A + p[b + B_C] * (om * A - th * sx * vx * xl) + sx * p[b + B_K] * p[b + B_E]
        sumR += R
        fy += sx * R
    g = p[P_G]
    return (F - mu * m * g - mu * sumR) / m, (fy - lat * mu * m * g) / m


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _cho_yaw_coeffs(p, f, x, vx, y, F):
    """theta'' = a0 - a1 theta - a2 theta' of [Cho2022] Eq. (10) with the pole state frozen (small angle)."""
    m = p[P_M]
    mu = p[P_MU]
    xl = 1.0 if f.travel_in_lever_arms else 0.0
    kk = 0.0
    cc = 0.0
    mom = F * (p[P_D] - y)
    for n in range(f.n_blocks):
        b = P_BLK0 + B_SIZE * n
        sx = _sgn(p[b + B_X])
        sy = _sgn(p[b + B_Y])
        A = sx * (p[b + B_X] - xl * x)
        B = sy * (p[b + B_Y] - y)
        arm = A + mu * sy * B
        k = p[b + B_K]
        c = p[b + B_C]
        kk += arm * (k * A - c * sx * vx * xl)
        cc += arm * c * A
        extra = sx * k * p[b + B_E]
        mom -= (p[P_PAW] if f.pa_arm else arm) * extra
    inertia = p[P_IC] + m * ((x - p[P_XC]) ** 2 + (y - p[P_YC]) ** 2)
    return mom / inertia, kk / inertia, cc / inertia


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _oscillator(a0, a1, a2, th, om, tau):
    """Exact solution of theta'' + a2 theta' + a1 theta = a0 after time tau (a1 > 0)."""
    eq = a0 / a1
    u0 = th - eq
    v0 = om
    alpha = 0.5 * a2
    D = alpha * alpha - a1
    x2 = D * tau * tau
    if abs(x2) < 1e-4:
        C = 1.0 + x2 / 2.0 + x2 * x2 / 24.0
        S = tau * (1.0 + x2 / 6.0 + x2 * x2 / 120.0)
    elif D < 0.0:
        w = math.sqrt(-D)
        C = math.cos(w * tau)
        S = math.sin(w * tau) / w
    else:
        w = math.sqrt(D)
        C = math.cosh(w * tau)
        S = math.sinh(w * tau) / w
    e = math.exp(-alpha * tau)
    u = e * (u0 * C + (v0 + alpha * u0) * S)
    v = e * (v0 * C - (a1 * u0 + alpha * v0) * S)
    return eq + u, v


@nb.njit(cache=True, no_cfunc_wrapper=True)
def _cho_exact_step(form, p, f, t, dt, z, a_ref, k, tmp):
    """[Cho2022] Eq. (10), small angle: the yaw oscillator solved exactly over the step.

    With the pole state (x_p, x_p', y_p, y_p') frozen at the predicted step
    midpoint, Eq. (10)'s moment equation is the linear oscillator
    ``theta'' = a0 - a1 theta - a2 theta'`` (:func:`_cho_yaw_coeffs`), solved in
    closed form (:func:`_oscillator`); the pole then moves with its Eq. (10)
    accelerations integrated by Simpson's rule on the exact yaw at 0, dt/2, dt.
    Exact in the stiff yaw mode, second order in the slow change of the lever
    arms with the travel; the small-angle form drops terms of relative size
    theta^2 (~1e-11).
    """
    xp = z[0]
    vx = z[1]
    yp = z[2]
    vy = z[3]
    th = z[4]
    om = z[5]
    F = p[P_M] * a_ref
    ax0, ay0 = _cho_slow_acc(p, f, xp, vx, yp, th, om, F)
    h = dt
    hh = 0.5 * h
    xm = xp + vx * hh + 0.5 * ax0 * hh * hh
    vxm = vx + ax0 * hh
    ym = yp + vy * hh + 0.5 * ay0 * hh * hh
    a0, a1, a2 = _cho_yaw_coeffs(p, f, xm, vxm, ym, F)
    if not a1 > 0.0:
        hs = dt / 16
        for s in range(16):
            _rk4_step(form, p, f, t + s * hs, hs, z, a_ref, k, tmp)
        return
    thh, omh = _oscillator(a0, a1, a2, th, om, hh)
    th1, om1 = _oscillator(a0, a1, a2, th, om, h)
    axh, ayh = _cho_slow_acc(p, f, xm, vxm, ym, thh, omh, F)
    x1p = xp + vx * h + 0.5 * ax0 * h * h
    vx1p = vx + ax0 * h
    y1p = yp + vy * h + 0.5 * ay0 * h * h
    ax1, ay1 = _cho_slow_acc(p, f, x1p, vx1p, y1p, th1, om1, F)
    z[0] = xp + vx * h + h * h / 6.0 * (ax0 + 2.0 * axh)
    z[1] = vx + h / 6.0 * (ax0 + 4.0 * axh + ax1)
    z[2] = yp + vy * h + h * h / 6.0 * (ay0 + 2.0 * ayh)
    z[3] = vy + h / 6.0 * (ay0 + 4.0 * ayh + ay1)
    z[4] = th1
    z[5] = om1


def _advance(form, p, f, t, dt, z, a_ref, scheme, j, work):
    """One step of row ``j`` with the integrator that the type of ``scheme`` selects (:func:`_advance_impl`)."""


@overload(_advance, jit_options=_CALLEE_JIT)
def _advance_impl(form, p, f, t, dt, z, a_ref, scheme, j, work):
    """The step of the integrator given by the inputs tuple ``scheme``, chosen when the kernel is compiled.

    ``scheme`` is ``()`` for ``IMPLICIT_EULER``, ``(n_sub, v_switch)`` for
    ``RK4`` and ``(phi, gam, phih, gamh, n_sub, v_switch)`` for ``EXACT``
    (arrays over the rows, see :func:`integrate_rows`); ``form`` is the
    formulation marker (:data:`stagelab.lmstage.model.FORMS`). Each integrator
    and formulation is a signature of its own, so a run compiles only the
    steps and the equations of motion it takes. ``work`` (shape (WORK_ROWS, 6)): rows 0-3 stage derivatives, 4 stage
    state, 5 state at the step start, 6-11 the implicit step's Jacobian.
    """
    if len(scheme) == 2:
        return _rk4_stiction_step  # the step itself, no wrapper compiled around it
    if len(scheme) == 6 and form.instance_class is Cho2022Form:
        def cho_exact(form, p, f, t, dt, z, a_ref, scheme, j, work):
            _cho_exact_step(form, p, f, t, dt, z, a_ref, work[0:4], work[4])
        return cho_exact
    if len(scheme) == 6:
        def exact(form, p, f, t, dt, z, a_ref, scheme, j, work):
            phi, gam, phih, gamh, n_sub, v_switch = scheme
            _exact_step(form, p, f, t, dt, z, a_ref, phi[j], gam[j], phih[j], gamh[j], n_sub[j], v_switch[j],
                        work[0:4], work[4])
        return exact

    def implicit_euler(form, p, f, t, dt, z, a_ref, scheme, j, work):
        _implicit_euler_step(form, p, f, t, dt, z, a_ref, work[0], work[1], work[2], work[6:12], work[3])
    return implicit_euler


#: Rows of the work array of :func:`integrate_rows` (:func:`_advance_impl`).
WORK_ROWS = 12


@nb.njit(cache=True, nogil=True, no_cfunc_wrapper=True)
def integrate_rows(form, params, flags, z0, dt, nsteps, record_every, i_conv, i_window, traces, finals, metrics, window,
                   scheme, work, lo, hi):
    """Integrate the designs ``lo:hi`` of a batch on the same time grid (serial, without the GIL).

    Parameters
    ----------
    form : NewtonEulerForm or Cho2022Form
        The formulation of every row (:data:`stagelab.lmstage.model.FORMS`).
    params, flags : ndarray, shapes (n, P.SIZE) and (n,) of dtype FLAGS
        Parameter row [SI] and integer and boolean options of each design (:mod:`stagelab.lmstage.pack`).
    z0 : ndarray, shape (n, 6)
        Initial states.
    dt, nsteps : float, int
        Time step [s] and number of steps.
    record_every : int
        Store the state every ``record_every`` steps (and at t = 0); 0 stores nothing.
    i_conv, i_window : int
        Step index at which the converged yaw is read (end of acceleration); last one of the settling window
        (at most ``nsteps``).
    traces, finals, metrics, window : ndarray, shapes (n, nsteps // record_every + 1, 6), (n, 6), (n, 3), (n, i_window + 1)
        Written with the recorded states (if ``record_every > 0``), the final
        states, (yaw at ``i_conv`` [rad], -, peak |yaw| in the window [rad])
        and the yaw at the steps 0..i_window [rad] (the settling time is taken
        from it: :func:`stagelab.lmstage.metrics.window_settling`).
    scheme : tuple
        The integrator and its inputs per row. ``RK4``: ``(n_sub, v_switch)``,
        RK4 sub-steps per step where the stiction is stiff
        (:func:`_rk4_stiction_step`; 1: plain RK4) and the |x'| [m/s] below
        which they are taken. ``EXACT``: ``(phi, gam, phih, gamh, n_sub,
        v_switch)``, shapes (n, 6, 6), (n, 6, 4) twice, (n,), (n,): the exact
        (zero-order-hold) discretisation of the linear part over ``dt`` and
        ``dt/2`` (see :func:`_exact_step`) and the RK4 sub-steps near a
        velocity reversal. ``IMPLICIT_EULER``: ``()``.
    work : ndarray, shape (WORK_ROWS, 6)
        Work array of the calling thread (allocated by the caller: the kernel allocates nothing).
    lo, hi : int
        The rows to integrate (threads share a batch by row ranges).

    A design's result depends only on its own row, ``dt`` and its entries of
    ``scheme``, never on the batch or the row range. The loop over a row's
    steps is written out here, not called: one function to type and compile.
    """
    for j in range(lo, hi):
        p = params[j]
        f = flags[j]
        z = finals[j]
        trace = traces[j]
        yaw = window[j]
        for i in range(N_STATE):
            z[i] = z0[j, i]
        if record_every > 0:
            for i in range(N_STATE):
                trace[0, i] = z[i]
        yaw[0] = z[4]
        peak = 0.0
        theta_conv = z[4]
        for step in range(nsteps):
            t = step * dt
            a_ref, _, _ = reference(p, t + 0.5 * dt)
            _advance(form, p, f, t, dt, z, a_ref, scheme, j, work)
            k = step + 1
            th = z[4]
            if record_every > 0 and k % record_every == 0:
                r = k // record_every
                for i in range(N_STATE):
                    trace[r, i] = z[i]
            if k == i_conv:
                theta_conv = th
            if k <= i_window:
                yaw[k] = th
                if abs(th) > peak:
                    peak = abs(th)
        metrics[j, 0] = theta_conv
        metrics[j, 2] = peak


@nb.njit(cache=True, no_cfunc_wrapper=True)
def rhs_rows(form, params, flags, states, out):
    """The right-hand side of each row at its states: ``out[j, s] = f(0, states[j, s])``, shapes (n, m, 6) (serial).

    ``form``: the formulation of every row (:data:`stagelab.lmstage.model.FORMS`);
    ``a_ref`` is the row's profile acceleration (``P_ACC``). The finite-difference
    Jacobians of the step choice (:mod:`stagelab.lmstage.steps`) are built
    around it in NumPy: one call of the right-hand side to compile.
    """
    for j in range(states.shape[0]):
        p = params[j]
        f = flags[j]
        for s in range(states.shape[1]):
            form_rhs(form, p, f, 0.0, states[j, s], p[P_ACC], out[j, s])
