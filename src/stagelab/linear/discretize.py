"""Exact zero-order-hold discretisation, with parameter sensitivities.

With the input held over a sample, ``x' = A x + B u`` is exactly
``x[k+1] = Ad x[k] + Bd u[k]``, ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A t} dt B``,
from one matrix exponential of a block matrix::

    expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]

and, with Van Loan's block form, the exact derivatives of (Ad, Bd) along
(dA, dB)::

    expm([[A, 0, B], [dA, A, dB], [0, 0, 0]] dt) = [[Ad, 0, Bd], [dAd, Ad, dBd], [0, 0, I]]

:func:`zoh` evaluates one system with scipy's ``expm`` (Pade, scaling and
squaring) and a stack of systems (``A`` of shape (N, n, n)) with the compiled
kernel :func:`stagelab.linear._expm.expm_batch` (Taylor, scaling and squaring).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["zoh", "zoh_sensitivities"]


def zoh(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``x' = A x + B u``.

    Parameters
    ----------
    A : array_like, shape (n, n) or (N, n, n)
        State matrix [1/s] (a stack of N for batched systems).
    B : array_like, shape (n, m), (n,) or (N, n, m)
        Input matrix.
    dt : float
        Sampling period [s].

    Returns
    -------
    Ad, Bd : ndarray, shapes (..., n, n) and (..., n, m)
        Discrete state and input matrices (C and D are unchanged by ZOH).

    Raises
    ------
    StageConfigError
        If the shapes do not fit or ``dt`` is not a positive number.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim < 2:
        A = np.atleast_2d(A)
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B[:, None]
    n = A.shape[-1]
    if A.shape[-2] != n or B.shape[-2] != n:
        raise StageConfigError(f"expected A (n, n) and B (n, m), received {A.shape} and {B.shape}", key="A")
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise StageConfigError(f"expected a positive sampling period [s], received {dt!r}", key="dt")
    m = B.shape[-1]
    batch = np.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    blk = np.zeros(batch + (n + m, n + m))
    blk[..., :n, :n] = A
    blk[..., :n, n:] = B
    if blk.ndim == 2:
        from scipy.linalg import expm  # scipy.linalg takes ~0.4 s to import: loaded when a system is discretised

        E = expm(blk * dt)
        return E[:n, :n], E[:n, n:]
    from stagelab.linear._expm import expm_batch  # numba: compiled only when a stack is discretised

    E = expm_batch(np.ascontiguousarray(blk.reshape((-1, n + m, n + m)) * dt)).reshape(blk.shape)
    return np.ascontiguousarray(E[..., :n, :n]), np.ascontiguousarray(E[..., :n, n:])


def zoh_sensitivities(
    A: np.ndarray, B: np.ndarray, dA: Sequence[np.ndarray], dB: Sequence[np.ndarray], dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ZOH of ``(A, B)`` and the exact derivatives of ``(Ad, Bd)`` (Van Loan block exponential).

    Parameters
    ----------
    A, B : ndarray, shapes (n, n), (n, m)
        Continuous system [1/s].
    dA, dB : sequences of ndarray
        Their derivatives with respect to P parameters.
    dt : float
        Sampling period [s].

    Returns
    -------
    Ad, Bd : ndarray
    dAd, dBd : ndarray, shapes (P, n, n), (P, n, m)
    """
    n, m = B.shape
    P = len(dA)
    if P == 0:
        Ad, Bd = zoh(A, B, dt)
        return Ad, Bd, np.zeros((0, n, n)), np.zeros((0, n, m))
    dAd = np.empty((P, n, n))
    dBd = np.empty((P, n, m))
    E = np.zeros((2 * n + m, 2 * n + m))
    E[:n, :n] = A
    E[n : 2 * n, n : 2 * n] = A
    E[:n, 2 * n :] = B
    from scipy.linalg import expm  # scipy.linalg takes ~0.4 s to import: loaded when a system is discretised

    for j in range(P):
        E[n : 2 * n, :n] = dA[j]
        E[n : 2 * n, 2 * n :] = dB[j]
        F = expm(E * dt)
        dAd[j] = F[n : 2 * n, :n]
        dBd[j] = F[n : 2 * n, 2 * n :]
    Ad = F[:n, :n]
    Bd = F[:n, 2 * n :]
    return Ad, Bd, dAd, dBd
