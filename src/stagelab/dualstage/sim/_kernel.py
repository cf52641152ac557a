"""Compiled hot loop of the dual-stage closed-loop simulation (numba, ``cache=True``).

One call of :func:`run_chunk` advances the sampled-data loop of
[Pechgraber2025] Fig. 7 by a block of controller samples; there is no Python
per step. Per controller sample k (``t_k = k/fs``):

1. sensors: three interferometer beams (body points (x_j, z_j), exact small
   rotation geometry or the linearised matrix, plus structural-mode
   participation and noise), reconstructed to ``q_m = S^-1 s``; the proximity
   sensor on the pusher measures the gap ``(y1 + y2)/2 - y_pusher``;
2. decoupled PID + notch cascades (Eqs. (31)-(33)) on
   ``e_nu = U^-1(gamma) (q_ref - q_m)`` with the cross-faded transforms
   ``X(gamma) = (1 - gamma) X_st + gamma X_sl`` (Eq. (28), Fig. 7);
3. actuator forces ``F = W_r^-1 U^-T(gamma) f_dec + F_ff`` (Eq. (27)) checked
   against the force limit, plus actuator force noise;
4. coarse stage: stepper as a velocity source,
   ``v_p = p (omega_ff + P_cp (gap - gap_ref))`` with ``omega_ff`` of Eq. (30)
   in rev/s;
5. the plant integrated over ``1/fs`` with ``n_sub`` classical RK4 substeps,
   inputs held (zero-order hold).

Plant (``LoopConstants.nonlinear``): the nonlinear 5-coordinate Eq. (21) from the
generated code -- M(q) (Cholesky-factored), W(q) and the Coriolis/centrifugal
forces C(q, q') q' evaluated once per controller sample (their relative change
over 100 us is below 1e-6; the Coriolis forces are ~1e-10 N), the potential
forces dU/dq, damping, friction and inputs at every RK4 stage -- or a linear
5-coordinate model from given matrices (``Minv, D, K, W, g0``), used for the
exact ZOH cross-check and the benchmark. Disturbance forces (including the
spindle-angle-periodic ones, evaluated at the sample start) are held over the
sample like the actuator forces. Dynamic LuGre friction on the carts
(bristle states z1, z2; steady state = Eq. (22)). Optional structural modes
``eta'' + 2 zeta w eta' + w^2 eta = b.F + g.d`` seen by the sensors with
participation ``c``.

State ``x`` = [q (5), q' (5), z1, z2, s (nut travel), eta (nm), eta' (nm)]; the layouts of
the state, the recorded columns and a structural-mode row are named in
:mod:`stagelab.dualstage.sim.pack`, which builds every input.

Status codes returned: 0 ok, 1 actuator saturation, 2 tracking error beyond
the limit (unstable or diverged), 3 non-finite state, 4 actuator stroke (gap)
exceeded, 5 contact lost (spindle drive: the platform lifts off the pusher).
The Python side turns them into :class:`stagelab.errors.SimulationError`.
"""

from __future__ import annotations

import math
from pathlib import Path

from numba import njit

from stagelab._numba_cache import compile_estimate, drop_stale_cache

from stagelab.dualstage.model.kernels import (
    cholesky_factor,
    cholesky_substitute,
    coriolis_vector,
    input_matrix,
    mass_matrix,
    potential_gradient,
)
from stagelab.dualstage.sim.pack import (
    C_B,
    C_BEAMS,
    C_D,
    C_D_CONTACT,
    C_ERROR_LIMIT,
    C_F_MAX,
    C_FS,
    C_GAP_LIMIT,
    C_GAP_REF,
    C_K_CONTACT,
    C_P_CP,
    C_PITCH,
    C_R_C,
    C_R_S,
    C_R_V,
    C_SIGMA0,
    C_SIGMA1,
    C_SINV,
    C_SP_PART,
    C_THETA_LIMIT,
    C_TIN,
    C_TOUT,
    C_V0,
    C_WR,
    I_CLIP,
    I_COARSE,
    I_EXACT_SENSORS,
    I_FEEDBACK,
    I_FRICTION,
    I_N_MODES,
    I_N_SUB,
    MODE_B,
    MODE_C,
    MODE_F,
    MODE_G,
    MODE_ZETA,
    OUT_F,
    OUT_FRICTION,
    OUT_GAP,
    OUT_PUSHER,
    OUT_Q,
    OUT_QM,
    X_ETA,
    X_NUT,
    X_QD,
    X_Z1,
    X_Z2,
    Series,
)

__all__ = ["run_chunk", "run_batch", "lead_error"]


def _drop_stale_cache(here=None) -> bool:
    """Delete this module's numba cache when the code it compiles in has changed.

    numba's ``cache=True`` keys on this file only; the generated model code and
    the compiled pieces it calls (``model/_generated.py``, ``model/kernels.py``) are compiled
    into the cached kernel too, so a regenerated model would otherwise keep
    running the old code; ``pack.py`` defines the input groups of the cached
    signatures and the layout constants frozen into the compiled code. A stamp of their contents sits beside the cache
    (``__pycache__/_kernel.deps``); when it differs, the cached ``_kernel.*.nbi/nbc``
    files are deleted there and, if ``NUMBA_CACHE_DIR`` is set, under that
    directory (numba then caches there instead). Returns True if it deleted.

    ``here`` is the package directory (tests pass a temporary one).
    """
    here = Path(__file__).resolve().parent if here is None else Path(here)
    return drop_stale_cache("_kernel", ("../model/_generated.py", "../model/kernels.py", "pack.py"), here)


_drop_stale_cache()
#: CPU seconds a first run spends compiling the closed loop (the model pieces and run_chunk) on a 2-core machine
compile_estimate(__name__, 9.0)

# Every function of this module is compiled without numba's reference counting (``_nrt=False``): nothing
# here allocates (the work arrays come from the caller), so counting array references would be about 700
# calls emitted, optimised and pruned for nothing (half the loop's code before optimisation). Their arrays
# carry no reference count, so the model pieces they call (which count) find nothing to count. None of
# them returns an array to a function that counts references.
#: A stage compiled on its own (typed once per signature; LLVM inlines it into its caller).
_stage = njit(nogil=True, error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True, forceinline=True,
              _nrt=False)
#: A stage typed inside its caller (numba IR inlining): no compiled copy of its own, so its code is
#: optimised once, in the caller, instead of once per level of the call chain.
_inline = njit(nogil=True, error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True, inline="always",
               _nrt=False)


@_stage
def _stribeck(v, rc, rs, v0):  # pragma: no cover - compiled
    """g(v) = r_c + (r_s - r_c) exp(-(v/v0)^2) of Eq. (22); the exponential is below 4e-18 past (v/v0)^2 = 40."""
    r = v / v0
    r2 = r * r
    if r2 > 40.0:
        return rc
    return rc + (rs - rc) * math.exp(-r2)


@_stage
def _lugre(v, z, cf):  # pragma: no cover - compiled
    """Dynamic LuGre on a cart at velocity v, bristle state z: (force [N], z'); steady state = Eq. (22)."""
    s0 = cf[C_SIGMA0]
    dz = v - s0 * abs(v) * z / _stribeck(v, cf[C_R_C], cf[C_R_S], cf[C_V0])
    return s0 * z + cf[C_SIGMA1] * dz + cf[C_R_V] * v, dz


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def lead_error(s, pitch, lead_poly, lead_harm, out3):  # pragma: no cover - compiled
    """Pusher pose error (y, psi, theta) at nut travel s: polynomial trend + harmonics of the spindle angle."""
    for c in range(3):
        acc = 0.0
        sp = 1.0
        for i in range(lead_poly.shape[1]):
            acc += lead_poly[c, i] * sp
            sp *= s
        out3[c] = acc
    phi = s / pitch
    for h in range(lead_harm.shape[0]):
        # row: [order, amp_y, phase_y, amp_psi, phase_psi, amp_theta, phase_theta]
        arg = 2.0 * math.pi * lead_harm[h, 0] * phi
        for c in range(3):
            out3[c] += lead_harm[h, 1 + 2 * c] * math.sin(arg + lead_harm[h, 2 + 2 * c])
    return out3


@_stage
def _contact_force(x, j, vp, cf, contact, lp):  # pragma: no cover - compiled
    """Spindle drive: force of the pusher on the platform at actuator point j [N] (pushing > 0), lead error ``lp``."""
    # platform attack point j along y (linear): (W_r^T q_r)_j; pusher point: s + e_y + x_j psi_p - z_j theta_p
    pt = cf[C_WR + j] * x[0] + cf[C_WR + 3 + j] * x[2] + cf[C_WR + 6 + j] * x[4]
    ptd = cf[C_WR + j] * x[X_QD] + cf[C_WR + 3 + j] * x[X_QD + 2] + cf[C_WR + 6 + j] * x[X_QD + 4]
    pu = x[X_NUT] + lp[0] + contact[j, 0] * lp[1] - contact[j, 1] * lp[2] + contact[j, 2]
    return cf[C_K_CONTACT] * (pu - pt) + cf[C_D_CONTACT] * (vp - ptd)


@_stage
def _contact_forces(x, vp, cf, contact, lead_poly, lead_harm, u, lp):  # pragma: no cover - compiled
    """Spindle drive: pusher-platform contact forces added to ``u[0:3]``; ``lp`` receives the lead error."""
    lead_error(x[X_NUT], cf[C_PITCH], lead_poly, lead_harm, lp)
    for j in range(3):
        u[j] += _contact_force(x, j, vp, cf, contact, lp)


@_stage
def _linear_acc(q, qd, u, dgen, cf, lin, rhs, acc):  # pragma: no cover - compiled
    """Accelerations ``acc`` of the linear plant ``Minv (W u - D q' - K q - g0 + d)``."""
    Minv, Kl, Wl, g0 = lin
    for i in range(5):
        s = -g0[i] + dgen[i]
        for j in range(5):
            s += Wl[i, j] * u[j] - cf[C_D + 5 * i + j] * qd[j] - Kl[i, j] * q[j]
        rhs[i] = s
    for i in range(5):
        s = 0.0
        for j in range(5):
            s += Minv[i, j] * rhs[j]
        acc[i] = s


@_stage
def _rhs(x, F, dgen, vp, cf, ci, p, modes, lin, contact, lead_poly, lead_harm, q, qd, u, rhs, acc, cvec, gvec,
         lp, M5, W5, out):  # pragma: no cover - compiled
    """State derivative ``out = x'`` (work arrays passed in: no allocation, no slicing)."""
    nm = ci[I_N_MODES]
    for i in range(5):
        q[i] = x[i]
        qd[i] = x[X_QD + i]
    # actuator forces (dual stage) or constant pull + contact with the pusher (spindle mode)
    for j in range(3):
        u[j] = F[j]
    if contact is not None:
        _contact_forces(x, vp, cf, contact, lead_poly, lead_harm, u, lp)
    # cart friction, dynamic LuGre (steady state = [Pechgraber2025] Eq. (22))
    dz1 = 0.0
    dz2 = 0.0
    if ci[I_FRICTION]:
        u[3], dz1 = _lugre(qd[1], x[X_Z1], cf)
        u[4], dz2 = _lugre(qd[3], x[X_Z2], cf)
    else:
        u[3] = 0.0
        u[4] = 0.0
    if lin is None:
        # M5 holds the Cholesky factor of M(q), W5 = W(q) and cvec = C(q, q') q', all evaluated at the
        # start of the controller sample (relative change of M, W over 100 us < 1e-6; the Coriolis and
        # centrifugal forces are quadratic in rates of um/s and urad/s, ~1e-10 N); dU/dq per stage.
        potential_gradient(p, q, gvec)
        for i in range(5):
            s = -cvec[i] - gvec[i] + dgen[i]
            for j in range(5):
                s += W5[i, j] * u[j] - cf[C_D + 5 * i + j] * qd[j]
            rhs[i] = s
        cholesky_substitute(M5, rhs, acc)
    else:
        _linear_acc(q, qd, u, dgen, cf, lin, rhs, acc)
    for i in range(5):
        out[i] = qd[i]
        out[X_QD + i] = acc[i]
    out[X_Z1] = dz1
    out[X_Z2] = dz2
    out[X_NUT] = vp
    # structural modes: eta'' + 2 zeta w eta' + w^2 eta = b.F + g.d
    for m in range(nm):
        w = 2.0 * math.pi * modes[m, MODE_F]
        eta = x[X_ETA + m]
        etad = x[X_ETA + nm + m]
        a = -2.0 * modes[m, MODE_ZETA] * w * etad - w * w * eta
        for j in range(3):
            a += modes[m, MODE_B + j] * u[j]
        for i in range(5):
            a += modes[m, MODE_G + i] * dgen[i]
        out[X_ETA + m] = etad
        out[X_ETA + nm + m] = a


@_stage
def _frictions(x, cf, ci):  # pragma: no cover - compiled
    """Friction forces on carts 1 and 2 [N]; 0 without friction."""
    if not ci[I_FRICTION]:
        return 0.0, 0.0
    return _lugre(x[X_QD + 1], x[X_Z1], cf)[0], _lugre(x[X_QD + 3], x[X_Z2], cf)[0]


@_inline
def _sense(x, k, cf, ci, modes, series, contact, rd, qm, lp):  # pragma: no cover - compiled
    """1. Sensors at sample k: beams -> ``qm = S^-1 s``, lead error ``lp``; returns (pusher position, measured gap)."""
    B = cf[C_B]
    exact = ci[I_EXACT_SENSORS]
    nm = ci[I_N_MODES]
    y1 = x[0]
    y2 = x[2]
    th = x[4]
    psi = (y1 - y2) / B
    nifm = series.nifm
    nops = series.nops
    ifm_row = k if nifm.shape[0] > 1 else 0
    cth = math.cos(th)
    sth = math.sin(th)
    sps = math.sin(psi)
    for j in range(3):
        bx = cf[C_BEAMS + 2 * j]
        bz = cf[C_BEAMS + 2 * j + 1]
        if exact:
            # body point (bx, 0, bz) moved by R = Rx(theta) Rz(psi), d = [0, (y1+y2)/2, 0] (Eq. (5))
            r = 0.5 * (y1 + y2) + cth * sps * bx - sth * bz
        else:
            r = (0.5 + bx / B) * y1 + (0.5 - bx / B) * y2 - bz * th
        for m in range(nm):
            r += modes[m, MODE_C + j] * x[X_ETA + m]
        rd[j] = r + nifm[ifm_row, j]
    for i in range(3):
        qm[i] = cf[C_SINV + 3 * i] * rd[0] + cf[C_SINV + 3 * i + 1] * rd[1] + cf[C_SINV + 3 * i + 2] * rd[2]
    if contact is not None:
        lead_error(x[X_NUT], cf[C_PITCH], series.lead_poly, series.lead_harm, lp)
    else:
        lp[0] = 0.0
    y_push = x[X_NUT] + lp[0]
    gap = 0.5 * (y1 + y2) - y_push + nops[k if nops.shape[0] > 1 else 0]
    return y_push, gap


@_inline
def _control(k, cf, ci, sos, q_ref, F_ff, gam, zi, qm, e, en, ud, F):  # pragma: no cover - compiled
    """2./3. Errors ``e``, decoupled PID + notch cascades, actuator forces ``F`` (Eqs. (27), (28), (33))."""
    nsec = sos.shape[1]
    g = gam[k if gam.shape[0] > 1 else 0]
    kr = k if q_ref.shape[0] > 1 else 0
    kf = k if F_ff.shape[0] > 1 else 0
    for i in range(3):
        e[i] = q_ref[kr, i] - qm[i]
    if ci[I_FEEDBACK]:
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += ((1.0 - g) * cf[C_TIN + 3 * i + j] + g * cf[C_TIN + 9 + 3 * i + j]) * e[j]
            en[i] = s
        for ch in range(3):
            # [Pechgraber2025] Eq. (33): PID (Eq. (31)) and notches (Eq. (32)) as discrete SOS, TDF-II
            v = en[ch]
            for i in range(nsec):
                y = sos[ch, i, 0] * v + zi[ch, i, 0]
                zi[ch, i, 0] = sos[ch, i, 1] * v - sos[ch, i, 4] * y + zi[ch, i, 1]
                zi[ch, i, 1] = sos[ch, i, 2] * v - sos[ch, i, 5] * y
                v = y
            ud[ch] = v
        for i in range(3):
            s = F_ff[kf, i]
            for j in range(3):
                s += ((1.0 - g) * cf[C_TOUT + 3 * i + j] + g * cf[C_TOUT + 9 + 3 * i + j]) * ud[j]
            F[i] = s
    else:
        for i in range(3):
            F[i] = F_ff[kf, i]


@_stage
def _contact_lost(x, k, cf, omega_ff, contact, lp):  # pragma: no cover - compiled
    """Spindle drive: True when a pusher-platform contact would pull (it can only push, force >= 0)."""
    vpk = cf[C_PITCH] * omega_ff[k if omega_ff.shape[0] > 1 else 0]
    for j in range(3):
        if _contact_force(x, j, vpk, cf, contact, lp) < 0.0:
            return True
    return False


@_inline
def _advance(x, k, vp, Fn, cf, ci, p, modes, series, lin, contact, work):  # pragma: no cover - compiled
    """5. The plant over one sample: ``n_sub`` RK4 substeps, inputs held; False if M(q) is not positive definite."""
    ks, xt, qv, qdv, uu, rr, aa, cv, gv, lq, M5, W5, dg = work
    nx = x.shape[0]
    nsub = ci[I_N_SUB]
    h = 1.0 / cf[C_FS] / nsub
    dgen = series.dgen
    spindle = series.spindle
    dr = k if dgen.shape[0] > 1 else 0
    # spindle/stepper forces, periodic in the spindle angle phi = s/p, held over the sample like
    # every other disturbance (harmonics <= 40 Hz at 100 mm/s against the 10 kHz hold)
    fsp = 0.0
    if spindle.shape[0] > 0:
        phi = x[X_NUT] / cf[C_PITCH]
        for ih in range(spindle.shape[0]):
            fsp += spindle[ih, 1] * math.sin(2.0 * math.pi * spindle[ih, 0] * phi + spindle[ih, 2])
    for i in range(5):
        dg[i] = dgen[dr, i] + fsp * cf[C_SP_PART + i]
    if lin is None:
        for i in range(5):
            qv[i] = x[i]
        mass_matrix(p, qv, M5)
        if not cholesky_factor(M5):
            return False
        input_matrix(p, qv, W5)
        for i in range(5):
            qdv[i] = x[X_QD + i]
        coriolis_vector(p, qv, qdv, cv)
    for _ in range(nsub):
        # classical RK4: stage s evaluates x' at xt = x + a_s h k_(s-1) (a = 1/2, 1/2, 1)
        for s in range(4):
            src = x if s == 0 else xt
            kout = ks[s]
            _rhs(src, Fn, dg, vp, cf, ci, p, modes, lin, contact, series.lead_poly, series.lead_harm, qv, qdv, uu, rr,
                 aa, cv, gv, lq, M5, W5, kout)
            if s < 3:
                a = h if s == 2 else 0.5 * h
                for i in range(nx):
                    xt[i] = x[i] + a * kout[i]
        for i in range(nx):
            x[i] += h / 6.0 * (ks[0, i] + 2.0 * ks[1, i] + 2.0 * ks[2, i] + ks[3, i])
    return True


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def run_chunk(k0, k1, x, zi, cf, ci, p, modes, sos, series, lin, contact, out, rec_every, work,
              vec3):  # pragma: no cover - compiled
    """Advance the closed loop over samples ``k0 <= k < k1``.

    ``cf`` ... ``contact`` are the fields of :class:`stagelab.dualstage.sim.pack.LoopArgs`
    (``lin`` and ``contact`` None or a group: a run compiles the branches it takes only);
    ``work`` and ``vec3`` the work arrays of :func:`stagelab.dualstage.sim.pack.scratch`.
    ``x`` (state) and ``zi`` (controller SOS states, (3, nsec, 2)) are updated in place.
    ``out[(k - k0)//rec_every]`` receives the ``OUT_NAMES`` values at t_k for
    every ``rec_every``-th sample. Time-varying inputs with a single row are
    held constant. Returns ``(status, k)``: 0 and k1 when done, else the
    status code and the sample where it occurred.
    """
    nx = x.shape[0]
    nact = series.nact
    omega_ff = series.omega_ff
    f_max = cf[C_F_MAX]
    clip = ci[I_CLIP]
    coarse = ci[I_COARSE]
    F, Fn, rd, qm, e, en, ud, lp = vec3
    for k in range(k0, k1):
        y_push, gap = _sense(x, k, cf, ci, modes, series, contact, rd, qm, lp)
        _control(k, cf, ci, sos, series.q_ref, series.F_ff, series.gamma, zi, qm, e, en, ud, F)
        status = 0
        for i in range(3):
            if abs(F[i]) > f_max:
                if not clip:
                    status = 1
                F[i] = f_max if F[i] > 0.0 else -f_max
        na = k if nact.shape[0] > 1 else 0
        for i in range(3):
            Fn[i] = F[i] + nact[na, i]
        # ---------------------------------------------------- record t_k
        if (k - k0) % rec_every == 0:
            row = (k - k0) // rec_every
            for i in range(5):
                out[row, OUT_Q + i] = x[i]
            for i in range(3):
                out[row, OUT_QM + i] = qm[i]
                out[row, OUT_F + i] = Fn[i]
            out[row, OUT_PUSHER] = y_push
            out[row, OUT_GAP] = gap
            out[row, OUT_FRICTION], out[row, OUT_FRICTION + 1] = _frictions(x, cf, ci)
        if status != 0:
            return status, k
        # ---------------------------------------------------- checks
        for i in range(nx):
            if not math.isfinite(x[i]):
                return 3, k
        if contact is not None:
            if _contact_lost(x, k, cf, omega_ff, contact, lp):
                return 5, k
        else:
            if abs(e[0]) > cf[C_ERROR_LIMIT] or abs(e[1]) > cf[C_ERROR_LIMIT] or abs(e[2]) > cf[C_THETA_LIMIT]:
                return 2, k
            if abs(gap - cf[C_GAP_REF]) > cf[C_GAP_LIMIT]:
                return 4, k
        # ---------------------------------------------------- 4. coarse stage
        of = omega_ff[k if omega_ff.shape[0] > 1 else 0]
        if contact is None:
            if coarse:
                of += cf[C_P_CP] * (gap - cf[C_GAP_REF])
        vp = cf[C_PITCH] * of  # [Pechgraber2025] Eq. (30): omega in rev/s, v = p omega
        if not _advance(x, k, vp, Fn, cf, ci, p, modes, series, lin, contact, work):
            return 3, k
    return 0, k1


@_stage
def _run_series(s, off, r):  # pragma: no cover - compiled
    """Run ``r``'s per-sample inputs: rows ``off[i, r]:off[i, r + 1]`` of each field ``i``."""
    return Series(s.q_ref[off[0, r]:off[0, r + 1]], s.F_ff[off[1, r]:off[1, r + 1]],
                  s.omega_ff[off[2, r]:off[2, r + 1]], s.gamma[off[3, r]:off[3, r + 1]],
                  s.dgen[off[4, r]:off[4, r + 1]], s.nact[off[5, r]:off[5, r + 1]],
                  s.nifm[off[6, r]:off[6, r + 1]], s.nops[off[7, r]:off[7, r + 1]],
                  s.spindle[off[8, r]:off[8, r + 1]], s.lead_poly[off[9, r]:off[9, r + 1]],
                  s.lead_harm[off[10, r]:off[10, r + 1]])


@_stage
def _run_lin(lin, r):  # pragma: no cover - compiled
    """Run ``r``'s linear plant (None for Eq. (21))."""
    if lin is None:
        return None
    return lin[0][r], lin[1][r], lin[2][r], lin[3][r]


@_stage
def _run_contact(contact, r):  # pragma: no cover - compiled
    """Run ``r``'s pusher-platform contact geometry (None in the dual-stage mode)."""
    if contact is None:
        return None
    return contact[r]


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _batch_run(r, k0, k1, X, ZI, CF, CI, P, MODES, SOS, series, off, lin, contact, out, out_off, rec_every, status,
               kstop, work, vec3):  # pragma: no cover - compiled
    """Run ``r`` of :func:`run_batch` (its own compiled function: the parallel loop stays a plain call)."""
    n = off[0, r + 1] - off[0, r]
    if status[r] != 0 or k0 >= n:
        return
    sr = _run_series(series, off, r)
    st, kk = run_chunk(k0, min(k1, n), X[r], ZI[r], CF[r], CI[r], P[r], MODES[r], SOS[r], sr, _run_lin(lin, r),
                       _run_contact(contact, r), out[out_off[r] + k0 // rec_every:out_off[r + 1]], rec_every, work,
                       vec3)
    status[r] = st
    kstop[r] = kk


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def run_batch(runs, k0, k1, X, ZI, CF, CI, P, MODES, SOS, series, off, lin, contact, out, out_off, rec_every, status,
              kstop, work, vec3):  # pragma: no cover - compiled
    """Advance the runs ``runs`` (indices) of a batch over samples ``k0 <= k < min(k1, n_r)``.

    Each run is :func:`run_chunk` on its own views, so a batch reproduces the
    single runs bit for bit. ``X`` (runs, nx) and ``ZI`` (runs, 3, nsec, 2)
    are the states; ``CF`` ... ``SOS``, ``lin`` and ``contact`` the fields of
    :class:`stagelab.dualstage.sim.pack.BatchInputs` with a leading run axis;
    ``series`` their per-sample inputs stacked along the first axis, run ``r``
    owning rows ``off[i, r]:off[i, r + 1]`` of field ``i`` (its row count is
    its length, or 1 = held). Run ``r`` records into
    ``out[out_off[r]:out_off[r + 1]]``. ``status`` and ``kstop`` (per run)
    receive run_chunk's result; runs with a nonzero status, or already past
    their last sample, are skipped. ``work`` and ``vec3`` are the calling
    thread's work arrays (:func:`stagelab.dualstage.sim.pack.scratch`). The GIL is released (``nogil``): threads
    calling this on disjoint ``runs`` run in parallel. (numba's ``prange``
    cannot capture the namedtuple groups: its parallel wrapper takes scalars
    and arrays only.)
    """
    for i in range(runs.shape[0]):
        _batch_run(runs[i], k0, k1, X, ZI, CF, CI, P, MODES, SOS, series, off, lin, contact, out, out_off, rec_every,
                   status, kstop, work, vec3)
