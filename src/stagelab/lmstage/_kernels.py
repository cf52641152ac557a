"""Compiled time integrators of the yaw model, batched over designs (numba).

Two fixed-step schemes, both run with one step per loop iteration inside a
compiled loop (no Python on the hot path) and parallel over designs:

``rk4``
    Classical Runge-Kutta of order 4; the accurate default. The step is
    chosen from the fastest mode of the batch (``omega_max dt <= 0.05``) and
    the profile breakpoints fall on the grid; :func:`stagelab.lmstage.simulate`
    checks convergence by step halving.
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

import numba as nb
import numpy as np

from .model import N_STATE, reference, rhs

__all__ = ["integrate_batch", "RK4", "IMPLICIT_EULER"]

RK4 = 0
IMPLICIT_EULER = 1


@nb.njit(cache=True)
def _rk4_step(p, t, dt, z, a_ref, k1, k2, k3, k4, tmp):
    rhs(p, t, z, a_ref, k1)
    for i in range(N_STATE):
        tmp[i] = z[i] + 0.5 * dt * k1[i]
    rhs(p, t + 0.5 * dt, tmp, a_ref, k2)
    for i in range(N_STATE):
        tmp[i] = z[i] + 0.5 * dt * k2[i]
    rhs(p, t + 0.5 * dt, tmp, a_ref, k3)
    for i in range(N_STATE):
        tmp[i] = z[i] + dt * k3[i]
    rhs(p, t + dt, tmp, a_ref, k4)
    for i in range(N_STATE):
        z[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@nb.njit(cache=True)
def _implicit_euler_step(p, t, dt, z, a_ref, f0, f1, zn, jac, res):
    """Backward Euler with Newton iterations (finite-difference Jacobian)."""
    t1 = t + dt
    for i in range(N_STATE):
        zn[i] = z[i]
    for it in range(8):
        rhs(p, t1, zn, a_ref, f0)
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
                rhs(p, t1, zn, a_ref, f1)
                zn[j] = old
                for i in range(N_STATE):
                    jac[i, j] = -dt * (f1[i] - f0[i]) / h
                jac[j, j] += 1.0
        delta = np.linalg.solve(jac, res)
        for i in range(N_STATE):
            zn[i] -= delta[i]
    for i in range(N_STATE):
        z[i] = zn[i]


@nb.njit(cache=True)
def _integrate_one(p, z0, dt, nsteps, method, record_every, i_conv, i_window, band, trace, final, metrics):
    z = z0.copy()
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    jac = np.empty((N_STATE, N_STATE))
    if record_every > 0:
        for i in range(N_STATE):
            trace[0, i] = z[i]
    # online settling detector: envelope of the yaw oscillation (see metrics.settling_time)
    th_prev2 = z[4]
    th_prev = z[4]
    n_ext = 0
    e0 = 0.0
    e1 = 0.0
    t1 = 0.0
    big_amp = 0.0
    big_t = 0.0
    pending = False
    settle = 0.0
    peak = 0.0
    theta_conv = z[4]
    for step in range(nsteps):
        t = step * dt
        a_ref, _, _ = reference(p, t + 0.5 * dt)
        if method == RK4:
            _rk4_step(p, t, dt, z, a_ref, k1, k2, k3, k4, tmp)
        else:
            _implicit_euler_step(p, t, dt, z, a_ref, k1, k2, k3, jac, k4)
        k = step + 1
        th = z[4]
        if record_every > 0 and k % record_every == 0:
            r = k // record_every
            for i in range(N_STATE):
                trace[r, i] = z[i]
        if k == i_conv:
            theta_conv = th
        if k <= i_window:
            if abs(th) > peak:
                peak = abs(th)
            if k >= 2 and (th_prev - th_prev2) * (th - th_prev) < 0.0:
                # extremum at sample k-1
                e2 = th_prev
                t2 = (k - 1) * dt
                if n_ext >= 2:
                    amp = abs(e1 - 0.5 * (e0 + e2)) * 0.5  # amplitude at the middle extremum (time t1)
                    if amp > band:
                        big_amp = amp
                        big_t = t1
                        pending = True
                    elif pending:
                        if amp < big_amp:
                            settle = big_t + (t1 - big_t) * math.log(big_amp / band) / math.log(big_amp / amp)
                        else:
                            settle = t1
                        pending = False
                e0 = e1
                e1 = e2
                t1 = t2
                n_ext += 1
            if k == i_window and pending:
                settle = np.nan
        th_prev2 = th_prev
        th_prev = th
    for i in range(N_STATE):
        final[i] = z[i]
    metrics[0] = theta_conv
    metrics[1] = settle
    metrics[2] = peak


@nb.njit(cache=True, parallel=True)
def integrate_batch(params, z0, dt, nsteps, method, record_every, i_conv, i_window, band, traces, finals, metrics):
    """Integrate every design of a batch on the same time grid.

    Parameters
    ----------
    params : ndarray, shape (n, P.SIZE)
        One parameter vector per design [SI].
    z0 : ndarray, shape (n, 6)
        Initial states.
    dt : float
        Time step [s].
    nsteps : int
        Number of steps.
    method : int
        ``RK4`` or ``IMPLICIT_EULER``.
    record_every : int
        Store the state every ``record_every`` steps (and at t = 0); 0 stores nothing.
    i_conv : int
        Step index at which the converged yaw is read (end of acceleration).
    i_window : int
        Last step index of the settling window.
    band : float
        Settling band [rad].
    traces : ndarray, shape (n, nsteps // record_every + 1, 6)
        Written with the recorded states (ignored if ``record_every == 0``).
    finals : ndarray, shape (n, 6)
        Written with the final states.
    metrics : ndarray, shape (n, 3)
        Written with (yaw at ``i_conv`` [rad], settling time [s] (NaN if not
        settled in the window), peak |yaw| in the window [rad]).
    """
    n = params.shape[0]
    for j in nb.prange(n):
        _integrate_one(
            params[j], z0[j], dt, nsteps, method, record_every, i_conv, i_window, band, traces[j], finals[j], metrics[j]
        )
