"""Exact discrete-time closed loop of the linear stiction model, [Pechgraber2025] Eq. (23) with Table 1.

The reference the nonlinear simulation is checked against (and the benchmark's
linear loop): the plant sampled with a zero-order hold, the controller's SOS
cascades as state space (:func:`sos_statespace`), and the stationary output
covariance for white inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.sim.controller_setup import ControlSetup, control_setup
from stagelab.linear.discretize import zoh

__all__ = ["sos_statespace", "LinearClosedLoop", "linear_closed_loop"]


def sos_statespace(sos: np.ndarray):
    """(A, B, C, D) of a discrete SOS cascade in the kernel's transposed direct form II.

    Per section: ``y = b0 u + s0``, ``s0' = (b1 - a1 b0) u - a1 s0 + s1``,
    ``s1' = (b2 - a2 b0) u - a2 s0``; sections in series.
    """
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for b0, b1, b2, _, a1, a2 in sos:
        As = np.array([[-a1, 1.0], [-a2, 0.0]])
        Bs = np.array([[b1 - a1 * b0], [b2 - a2 * b0]])
        Cs = np.array([[1.0, 0.0]])
        Ds = np.array([[b0]])
        n = A.shape[0]
        # series: u -> (A, B, C, D) -> (As, Bs, Cs, Ds)
        A = np.block([[A, np.zeros((n, 2))], [Bs @ C, As]])
        B = np.vstack([B, Bs @ D])
        C = np.hstack([Ds @ C, Cs])
        D = Ds @ D
    return A, B, C, D


@dataclass(frozen=True, eq=False)
class LinearClosedLoop:
    """Exact discrete-time closed loop of the linear stiction model with the discrete controller.

    The plant ``M q'' + D q' + K q = W F`` (stiction regime, Eq. (23)) is
    sampled exactly with a zero-order hold (``expm`` of the augmented matrix);
    the controller is the same SOS cascade per decoupled channel, in the
    stiction transforms (gamma = 0), sensors linear and ideal except for
    additive beam noise. Deviation variables around the gravity equilibrium.

    ``X[k+1] = A X[k] + B w[k]``, ``z[k] = C X[k] + D w[k]`` with
    ``w = [q_ref (3), beam noise (3), actuator force (3)]`` and
    ``z = [q (3), F (3)]`` (F the applied forces: feedback + feed-forward/noise input).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    def simulate(self, w: np.ndarray) -> np.ndarray:
        """Outputs ``z[k]`` (N, 6) for inputs ``w[k]`` (N, 9), zero initial state."""
        w = np.asarray(w, dtype=float)
        X = np.zeros(self.A.shape[0])
        z = np.empty((w.shape[0], self.C.shape[0]))
        for k in range(w.shape[0]):
            z[k] = self.C @ X + self.D @ w[k]
            X = self.A @ X + self.B @ w[k]
        return z

    def output_covariance(self, input_cov: np.ndarray) -> np.ndarray:
        """Stationary covariance of ``z`` for white inputs with covariance ``input_cov`` (9x9).

        ``P = sum_k A^k Q A^kT`` (the discrete Lyapunov equation ``P = A P A^T + Q``)
        by Smith's doubling, ``P <- P + A P A^T``, ``A <- A^2``, until ``A^(2^i)``
        vanishes. scipy's ``solve_discrete_lyapunov`` (bilinear method) is not
        used: with the notch and integrator poles at |z| > 0.998 it is off by up
        to 7 % on some realisations of the same loop.
        """
        Q = self.B @ input_cov @ self.B.T
        P = Q.copy()
        Ak = self.A.copy()
        for _ in range(64):
            P = P + Ak @ P @ Ak.T
            Ak = Ak @ Ak
            if np.max(np.abs(Ak)) < 1e-300 ** 0.5:
                break
        return self.C @ P @ self.C.T + self.D @ input_cov @ self.D.T

    def is_stable(self) -> bool:
        """All closed-loop eigenvalues inside the unit circle."""
        return bool(np.max(np.abs(np.linalg.eigvals(self.A))) < 1.0)


def linear_closed_loop(stage="pechgraber2025", control: ControlSetup | None = None, fs: float = 10_000.0) -> LinearClosedLoop:
    """Build :class:`LinearClosedLoop` for ``stage`` (Table 1 controller unless ``control``).

    Parameters
    ----------
    stage : DualStage, str or Path
        Stage (see :func:`stagelab.dualstage.load`).
    control : ControlSetup, optional
        Discrete controller; :func:`control_setup` of the stage if None.
    fs : float
        Sample rate [Hz].
    """
    st = load(stage)
    ctl = control if control is not None else control_setup(st, fs)
    lm = linear_model(st, "stiction")
    A_c, B_c, _, _ = lm.state_matrices()
    dt = 1.0 / fs
    Ad, Bd = zoh(A_c, B_c, dt)
    Cq = np.hstack([np.eye(3), np.zeros((3, 3))])
    Sinv = np.linalg.inv(st.interferometer_matrix())
    blocks = [sos_statespace(ctl.sos[c]) for c in range(3)]
    nc = sum(b[0].shape[0] for b in blocks)
    Ac = np.zeros((nc, nc))
    Bc = np.zeros((nc, 3))
    Cc = np.zeros((3, nc))
    Dc = np.zeros((3, 3))
    o = 0
    for c, (a, b, cc, d) in enumerate(blocks):
        k = a.shape[0]
        Ac[o:o + k, o:o + k] = a
        Bc[o:o + k, c] = b[:, 0]
        Cc[c, o:o + k] = cc[0]
        Dc[c, c] = d[0, 0]
        o += k
    Tin, Tout = ctl.Tin[0], ctl.Tout[0]
    # e = Tin (r - Cq x - Sinv n);  F = Tout (Cc xc + Dc e) + f
    Ge_x = -Tin @ Cq
    Ge_w = np.hstack([Tin, -Tin @ Sinv, np.zeros((3, 3))])
    GF_x = Tout @ Dc @ Ge_x
    GF_c = Tout @ Cc
    GF_w = Tout @ Dc @ Ge_w + np.hstack([np.zeros((3, 6)), np.eye(3)])
    A = np.block([[Ad + Bd @ GF_x, Bd @ GF_c], [Bc @ Ge_x, Ac]])
    B = np.vstack([Bd @ GF_w, Bc @ Ge_w])
    C = np.block([[Cq, np.zeros((3, nc))], [GF_x, GF_c]])
    D = np.vstack([np.zeros((3, 9)), GF_w])
    return LinearClosedLoop(A=A, B=B, C=C, D=D, dt=dt)
