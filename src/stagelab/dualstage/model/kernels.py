"""Compiled (numba) kernels of the [Pechgraber2025] Eq. (21) model for simulators.

Importing this module imports numba (the rest of :mod:`stagelab.dualstage`
does not); every kernel compiles lazily on its first call and is cached on
disk (``cache=True``). All take the parameter vector ``p`` of
:meth:`DualStage.param_vector` (order :data:`PARAM_NAMES`, float64) and
float64 arrays:

- ``mass_matrix(p, q, out5x5)``, ``coriolis_vector(p, q, qd, out5)``,
  ``potential_gradient(p, q, out5)``, ``input_matrix(p, q, out5x5)``,
  ``cholesky_factor(A)``, ``cholesky_substitute(L, b, out)``: the pieces the
  closed loop links in, callable from compiled code only (no CPython wrapper;
  from Python, :mod:`stagelab.dualstage.model.equations` evaluates the same
  generated code);
- ``damping_matrix(p, out5x5)``: the generated code, compiled as it is;
- ``kinetic_energy(p, q, qd)``, ``potential_energy(p, q)``; ``linear_stiction(p, M, D, K, W)``,
  ``linear_sliding(p, r_v, cart, M, D, K, W)``, ``linear_full(p, M, D, K, W)`` (Eqs. (23)-(25));
- ``accelerations(p, q, qd, u, out5)``: q'' of Eq. (21) for
  u = [F_a, F_b, F_c, F_r1, F_r2] [N] (Cholesky solve of M(q), no allocation
  beyond small stack arrays);
- ``state_derivative(p, x, u, out10)``: x' for x = [q, q'];
- ``rk4_step(p, x, u, h, out10)``: one classical Runge-Kutta step with u held;
- friction: ``lugre_static``, ``lugre_force``, ``lugre_dzdt``, ``lugre_z_step``
  (see :mod:`stagelab.physics.friction`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from stagelab._numba_cache import drop_stale_cache
from stagelab.physics import friction as _friction
from stagelab.dualstage.model import _generated as _g
from stagelab.dualstage.model._generated import PARAM_NAMES

__all__ = [
    "PARAM_NAMES",
    "mass_matrix",
    "coriolis_vector",
    "potential_gradient",
    "damping_matrix",
    "input_matrix",
    "kinetic_energy",
    "potential_energy",
    "linear_stiction",
    "linear_sliding",
    "linear_full",
    "accelerations",
    "state_derivative",
    "rk4_step",
    "lugre_static",
    "lugre_force",
    "lugre_dzdt",
    "lugre_z_step",
    "stribeck",
    "coulomb",
]


def _drop_stale_cache(here=None) -> bool:
    """Delete the numba cache of the kernels defined in this file when the model code they call changed.

    numba's ``cache=True`` keys a cached function on its own source file only.
    ``accelerations``, ``state_derivative``, ``rk4_step`` (defined here) compile the
    generated model of ``_generated.py`` into themselves, so after
    ``python -m stagelab.dualstage.model.derive`` rewrites that file they would keep running
    the old model. A stamp of ``_generated.py`` sits beside the cache
    (``__pycache__/kernels.deps``); when it differs, the cached ``kernels.*.nbi/nbc``
    files are deleted there and, if ``NUMBA_CACHE_DIR`` is set, under that directory.
    (The kernels compiled straight from ``_generated.py`` and ``friction.py`` are keyed
    on those files and need nothing.) Returns True if it deleted. ``here`` is the
    package directory (tests pass a temporary one).
    """
    here = Path(__file__).resolve().parent if here is None else Path(here)
    return drop_stale_cache("kernels", ("_generated.py",), here)


_drop_stale_cache()

_jit = njit(cache=True, nogil=True, no_cfunc_wrapper=True)  # no C-callable wrapper: nothing takes these as first-class functions
#: The pieces called from compiled code only: no CPython wrapper to compile either. Reference counting
#: stays on whoever calls them first (``_nrt=True``: numba would otherwise compile them with the
#: closed loop's ``_nrt=False``, and the cached copy would then be linked into ``accelerations``, which counts).
_piece = njit(cache=True, nogil=True, no_cfunc_wrapper=True, no_cpython_wrapper=True, _nrt=True)

mass_matrix = _piece(_g.mass_matrix)
coriolis_vector = _piece(_g.coriolis_vector)
potential_gradient = _piece(_g.potential_gradient)
damping_matrix = _jit(_g.damping_matrix)
input_matrix = _piece(_g.input_matrix)
kinetic_energy = _jit(_g.kinetic_energy)
potential_energy = _jit(_g.potential_energy)
linear_stiction = _jit(_g.linear_stiction)
linear_sliding = _jit(_g.linear_sliding)
linear_full = _jit(_g.linear_full)

stribeck = _jit(_friction.stribeck)
coulomb = _jit(_friction.coulomb)
lugre_static = _jit(_friction.lugre_static)
lugre_dzdt = _jit(_friction.lugre_dzdt)
lugre_force = _jit(_friction.lugre_force)
lugre_z_step = _jit(_friction.lugre_z_step)


@_piece
def cholesky_factor(A):
    """In-place lower Cholesky factor of a small SPD matrix; False if it is not positive definite.

    Column by column, the diagonal entry first (one loop nest for both kinds of
    entry: numba types its body once).
    """
    n = A.shape[0]
    for j in range(n):
        for i in range(j, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            if i > j:
                A[i, j] = s / A[j, j]
            elif s <= 0.0:
                return False
            else:
                A[j, j] = math.sqrt(s)
    return True


@_piece
def cholesky_substitute(L, b, out):
    """Solve L L^T x = b into ``out`` given the factor of :func:`cholesky_factor`."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]
    return out


@_jit
def _cholesky_solve(A, b, out):
    """Solve A x = b for symmetric positive definite A (n small) into ``out``; A is overwritten."""
    if not cholesky_factor(A):
        raise ValueError("mass matrix is not positive definite")
    return cholesky_substitute(A, b, out)


@_jit
def accelerations(p, q, qd, u, out):
    """q'' of [Pechgraber2025] Eq. (21): M(q) q'' = W(q) u - C(q, q') q' - dU/dq - D_full q'."""
    M = np.empty((5, 5))
    W = np.empty((5, 5))
    D = np.empty((5, 5))
    c = np.empty(5)
    gu = np.empty(5)
    rhs = np.empty(5)
    mass_matrix(p, q, M)
    input_matrix(p, q, W)
    damping_matrix(p, D)
    coriolis_vector(p, q, qd, c)
    potential_gradient(p, q, gu)
    for i in range(5):
        s = -c[i] - gu[i]
        for j in range(5):
            s += W[i, j] * u[j] - D[i, j] * qd[j]
        rhs[i] = s
    return _cholesky_solve(M, rhs, out)


@_jit
def state_derivative(p, x, u, out):
    """x' = [q', q''] for x = [q, q'] (10,) of Eq. (21)."""
    acc = np.empty(5)
    accelerations(p, x[:5], x[5:], u, acc)
    for i in range(5):
        out[i] = x[5 + i]
        out[5 + i] = acc[i]
    return out


@_jit
def rk4_step(p, x, u, h, out):
    """One classical RK4 step of Eq. (21) over ``h`` [s] with inputs ``u`` held."""
    k1 = np.empty(10)
    k2 = np.empty(10)
    k3 = np.empty(10)
    k4 = np.empty(10)
    xt = np.empty(10)
    state_derivative(p, x, u, k1)
    for i in range(10):
        xt[i] = x[i] + 0.5 * h * k1[i]
    state_derivative(p, xt, u, k2)
    for i in range(10):
        xt[i] = x[i] + 0.5 * h * k2[i]
    state_derivative(p, xt, u, k3)
    for i in range(10):
        xt[i] = x[i] + h * k3[i]
    state_derivative(p, xt, u, k4)
    for i in range(10):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out
