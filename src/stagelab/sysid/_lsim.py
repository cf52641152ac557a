"""Compiled kernels of the grey-box identification: discrete LTI simulation
with forward sensitivities (numba).

Recursions (the fits simulate the ZOH-sampled model, e.g. [Pechgraber2025] Section 4):

    x[k+1]   = Ad x[k] + Bd u[k]
    s_j[k+1] = Ad s_j[k] + dAd_j x[k] + dBd_j u[k],     s_j = dx/dp_j

Plain loops on float64 arrays; compiled on first use and cached on disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from stagelab import _numba_cache  # noqa: F401  (stagelab's kernel cache location; before the first @njit)

__all__ = ["lsim", "lsim_sens"]


@njit(cache=True)
def _advance(Ad, Bd, x, u_k, xn):  # pragma: no cover - compiled
    """x <- Ad x + Bd u_k in place (``xn`` is scratch of length n)."""
    n = Ad.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Ad[i, j] * x[j]
        for j in range(Bd.shape[1]):
            acc += Bd[i, j] * u_k[j]
        xn[i] = acc
    for i in range(n):
        x[i] = xn[i]


@njit(cache=True)
def lsim(Ad, Bd, u, x0):  # pragma: no cover - compiled
    """x[k] for k = 0..N-1 of x[k+1] = Ad x[k] + Bd u[k], x[0] = x0; returns (N, n)."""
    N = u.shape[0]
    n = Ad.shape[0]
    X = np.empty((N, n))
    x = x0.copy()
    xn = np.empty(n)
    for k in range(N):
        for i in range(n):
            X[k, i] = x[i]
        _advance(Ad, Bd, x, u[k], xn)
    return X


@njit(cache=True)
def lsim_sens(Ad, Bd, dAd, dBd, u, x0, dx0, every=1):  # pragma: no cover - compiled
    """State and forward sensitivities at every ``every``-th sample; returns X (K, n), S (P, K, n), K = ceil(N / every)."""
    N = u.shape[0]
    n = Ad.shape[0]
    m = Bd.shape[1]
    P = dAd.shape[0]
    K = (N + every - 1) // every
    X = np.empty((K, n))
    S = np.empty((P, K, n))
    x = x0.copy()
    s = dx0.copy()
    xn = np.empty(n)
    sn = np.empty(n)
    for k in range(N):
        store = k % every == 0
        kk = k // every
        if store:
            for i in range(n):
                X[kk, i] = x[i]
        for p in range(P):
            if store:
                for i in range(n):
                    S[p, kk, i] = s[p, i]
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Ad[i, j] * s[p, j] + dAd[p, i, j] * x[j]
                for j in range(m):
                    acc += dBd[p, i, j] * u[k, j]
                sn[i] = acc
            for i in range(n):
                s[p, i] = sn[i]
        _advance(Ad, Bd, x, u[k], xn)
    return X, S
