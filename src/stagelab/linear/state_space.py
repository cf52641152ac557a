"""First-order state space of a second-order MIMO model.

    M q'' + D q' + K q = W u,   x = [q, q']:

    x' = A x + B u,   A = [[0, I], [-M^-1 K, -M^-1 D]],   B = [[0], [M^-1 W]]

with the analytic parameter derivatives ``d(M^-1 X) = M^-1 (dX - dM M^-1 X)``.
Used by the dual-stage linear models ([Pechgraber2025] Eq. (23)), the
grey-box identification and the exact discretisation of the LM-stage
newton-euler model ([Cho2022] Eq. (10)).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["second_order_state_space", "second_order_sensitivities", "position_output"]


def second_order_state_space(
    M: np.ndarray | None, D: np.ndarray, K: np.ndarray, W: np.ndarray, *, M_inv: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``M q'' + D q' + K q = W u`` with the state ``x = [q, q']``.

    Parameters
    ----------
    M : ndarray, shape (..., n, n) or None
        Mass matrix [kg, kg m, kg m^2]; None when ``M_inv`` is given.
    D, K : ndarray, shape (..., n, n)
        Damping [N s/m ...] and stiffness [N/m ...] matrices.
    W : ndarray, shape (..., n, m)
        Input matrix (generalised forces per input).
    M_inv : ndarray, shape (..., n, n), optional
        ``M^-1`` if already known (a stack of them for batched models).

    Returns
    -------
    A : ndarray, shape (..., 2n, 2n)
        State matrix [1/s].
    B : ndarray, shape (..., 2n, m)
        Input matrix.
    """
    Mi = np.linalg.inv(M) if M_inv is None else np.asarray(M_inv)
    K = np.asarray(K)
    n = K.shape[-1]
    m = np.shape(W)[-1]
    batch = np.broadcast_shapes(Mi.shape[:-2], K.shape[:-2], np.shape(D)[:-2], np.shape(W)[:-2])
    A = np.zeros(batch + (2 * n, 2 * n))
    A[..., :n, n:] = np.eye(n)
    A[..., n:, :n] = -Mi @ K
    A[..., n:, n:] = -Mi @ D
    B = np.zeros(batch + (2 * n, m))
    B[..., n:, :] = Mi @ W
    return A, B


def second_order_sensitivities(
    mats: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    dmats: tuple[Sequence[np.ndarray], Sequence[np.ndarray], Sequence[np.ndarray], Sequence[np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """``(A, B)`` and their derivatives ``dA_j, dB_j`` from those of ``M, D, K, W``.

    Parameters
    ----------
    mats : tuple of ndarray
        ``(M, D, K, W)`` at the parameter point.
    dmats : tuple of sequences of ndarray
        ``(dM, dD, dK, dW)``: for each parameter j, ``dM[j]`` etc. (same shapes).

    Returns
    -------
    A, B : ndarray
    dA, dB : list of ndarray
        Exact derivatives, ``dA = [[0, 0], [-M^-1 (dK - dM M^-1 K), -M^-1 (dD - dM M^-1 D)]]``,
        ``dB = [[0], [M^-1 (dW - dM M^-1 W)]]``.
    """
    M, D, K, W = mats
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    MiK, MiD, MiW = Mi @ K, Mi @ D, Mi @ W
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -MiK
    A[n:, n:] = -MiD
    B = np.zeros((2 * n, W.shape[1]))
    B[n:] = MiW
    dA, dB = [], []
    for dM, dD, dK, dW in zip(*dmats):
        a = np.zeros_like(A)
        a[n:, :n] = -Mi @ (dK - dM @ MiK)
        a[n:, n:] = -Mi @ (dD - dM @ MiD)
        b = np.zeros_like(B)
        b[n:] = Mi @ (dW - dM @ MiW)
        dA.append(a)
        dB.append(b)
    return A, B, dA, dB


def position_output(C: np.ndarray) -> np.ndarray:
    """``Cx = [C, 0]``: outputs ``y = C q`` in terms of the state ``x = [q, q']``."""
    C = np.atleast_2d(np.asarray(C, dtype=float))
    return np.hstack([C, np.zeros_like(C)])
