"""Modal decoupling of the reduced linear models, [Pechgraber2025] Eqs. (26)-(28).

For each friction regime the generalised eigenvalue problem of Eq. (26),
``lambda M u = K u``, gives the modal matrix ``U`` with ``U^T M_r U = I`` and
``U^T K U = diag(omega_i^2)``. The damping matrix is *not* diagonalised
(``D M^-1 K != K M^-1 D`` for the identified parameters, Eq. (26) text),
so Eq. (27) reads::

    nu'' + D' nu' + K_dec nu = f_dec,   D' = U^T D U,  K_dec = U^T K U,
    f_dec = U^T W_r f_r^e,              nu = U^-1 q_r.

The modes are named by their shape (``yaw``: y1 - y2; ``pitch``: theta;
``translation``: y1 + y2), ordered ``(yaw, pitch, translation)`` like the
paper's nu_1..nu_3 (Fig. 8: G_11 carries J_zz, G_33 loses k1 in sliding),
and their signs are aligned with the same reference shapes in both regimes,
so that the cross-faded transforms of Eq. (28) stay invertible.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import ModelError, StageConfigError
from stagelab.linear.modes import undamped_modes

__all__ = [
    "MODE_NAMES",
    "ModalDecoupling",
    "modal_decoupling",
    "TransformedPlant",
    "transformed_plant",
    "channel_response",
    "channel_ss",
    "gamma",
    "CrossFade",
    "BlendCheck",
    "blend_check",
]

#: Channel order of the decoupled coordinates nu.
MODE_NAMES = ("yaw", "pitch", "translation")

# Reference shapes in q_r = [y1, y2, theta] (units m, m, rad; compared in the M inner product).
_REFERENCE = {
    "yaw": np.array([1.0, -1.0, 0.0]),
    "pitch": np.array([0.0, 0.0, 1.0]),
    "translation": np.array([1.0, 1.0, 0.0]),
}


@dataclass(frozen=True, eq=False)
class ModalDecoupling:
    """Modal decoupling of one regime ([Pechgraber2025] Eqs. (26)-(27)).

    The transforms make the regime's mass and stiffness matrices diagonal, so
    that each decoupled channel is controlled as one SISO loop.

    Attributes
    ----------
    regime : str
        ``"stiction"`` or ``"sliding"``.
    names : tuple of str
        Channel names, :data:`MODE_NAMES`.
    U : ndarray, shape (3, 3)
        Modal matrix, columns = mode shapes in q_r [m, m, rad per unit nu].
    omega2 : ndarray, shape (3,)
        ``diag(U^T K U)`` [1/s^2] (may be ~0 or slightly negative for the
        sliding translation, which has no spring).
    D_prime : ndarray, shape (3, 3)
        ``U^T D U`` [1/s], full (residual coupling off the diagonal).
    K_dec : ndarray, shape (3, 3)
        ``U^T K U`` [1/s^2] (diagonal up to round-off).
    W : ndarray, shape (3, 3)
        Input matrix W_r of Eq. (24).
    shape_match : ndarray, shape (3,)
        M-weighted cosine of each mode with its reference shape [-].
    """

    regime: str
    names: tuple
    U: np.ndarray
    omega2: np.ndarray
    D_prime: np.ndarray
    K_dec: np.ndarray
    W: np.ndarray
    M: np.ndarray
    shape_match: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped modal frequencies ``sqrt(max(omega2, 0)) / 2 pi`` [Hz]."""
        return np.sqrt(np.maximum(self.omega2, 0.0)) / (2 * math.pi)

    @property
    def U_inv(self) -> np.ndarray:
        """``U^-1`` (= ``U^T M_r``): measurement transform ``nu = U^-1 q_r``."""
        return self.U.T @ self.M

    @property
    def force_transform(self) -> np.ndarray:
        """``W_r^-1 U^-T``: actuator forces from modal forces, ``f_r^e = W_r^-1 U^-T f_dec``."""
        return np.linalg.solve(self.W, np.linalg.inv(self.U.T))

    @property
    def residual_coupling(self) -> np.ndarray:
        """``|D'_ij| / sqrt(|D'_ii D'_jj|)`` off the diagonal (0 on it) [-]."""
        d = np.abs(np.diag(self.D_prime))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(self.D_prime) / np.sqrt(np.outer(d, d))
        np.fill_diagonal(r, 0.0)
        return r

    @property
    def max_residual_coupling(self) -> float:
        """Largest entry of :attr:`residual_coupling` [-]."""
        return float(np.nanmax(self.residual_coupling))

    def channel_sos(self, i: int) -> np.ndarray:
        """Continuous SOS of the decoupled channel ``1 / (s^2 + D'_ii s + omega_i^2)``."""
        return np.array([[0.0, 0.0, 1.0, 1.0, self.D_prime[i, i], self.omega2[i]]])

    def channel_coefficients(self, i: int) -> tuple[float, float, float]:
        """``(1, D'_ii, omega_i^2)``: the diagonal channel ``1 / (s^2 + D'_ii s + omega_i^2)`` of Eq. (27)."""
        return 1.0, float(self.D_prime[i, i]), float(self.omega2[i])

    def channel_response(self, i: int, f_hz) -> np.ndarray:
        """Diagonal channel ``1 / (s^2 + D'_ii s + omega_i^2)`` at ``f_hz`` [Hz] (Eq. (27))."""
        return channel_response(*self.channel_coefficients(i), f_hz)

    def channel_ss(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of the diagonal channel ``1 / (s^2 + D'_ii s + omega_i^2)``, state ``[nu_i, nu_i']``."""
        return channel_ss(*self.channel_coefficients(i))

    def plant_matrix(self, f_hz) -> np.ndarray:
        """Full decoupled plant ``G(s) = (s^2 I + s D' + K_dec)^-1``, shape (nf, 3, 3)."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
        A = s[:, None, None] ** 2 * np.eye(3) + s[:, None, None] * self.D_prime + self.K_dec
        return np.linalg.inv(A)

    def statespace(self):
        """(A, B, C, D) of the coupled plant in nu: x = [nu, nu'], input f_dec, output nu."""
        n = 3
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-self.K_dec, -self.D_prime]])
        B = np.vstack([np.zeros((n, n)), np.eye(n)])
        C = np.hstack([np.eye(n), np.zeros((n, n))])
        return A, B, C, np.zeros((n, n))

    def summary(self) -> dict:
        """JSON-friendly numbers."""
        return {
            "names": list(self.names),
            "frequencies_hz": self.frequencies_hz.tolist(),
            "omega2": self.omega2.tolist(),
            "D_prime": self.D_prime.tolist(),
            "U": self.U.tolist(),
            "U_inv": self.U_inv.tolist(),
            "force_transform": self.force_transform.tolist(),
            "max_residual_coupling": self.max_residual_coupling,
            "shape_match": self.shape_match.tolist(),
        }


def modal_decoupling(model) -> ModalDecoupling:
    """Decouple a reduced linear model (``.M``, ``.D``, ``.K``, ``.W``, ``.regime``).

    Solves Eq. (26) with :func:`stagelab.linear.modes.undamped_modes` (``U^T M U = I`` by
    construction), assigns each mode to the reference shape it resembles most
    (M-weighted cosine, best permutation) and orients it so that its M-inner
    product with that shape is positive.

    Raises
    ------
    ModelError
        If M is not symmetric positive definite or the shapes cannot be told
        apart (two modes resemble the same reference equally).
    """
    M, K, D, W = (np.asarray(getattr(model, k), dtype=float) for k in ("M", "K", "D", "W"))
    if M.shape != (3, 3):
        raise StageConfigError(f"expected a reduced 3x3 model (y1, y2, theta), received M of shape {M.shape}",
                               key="model.M")
    if not np.allclose(M, M.T, rtol=1e-12, atol=0):
        raise ModelError("mass matrix is not symmetric; expected M = M^T")
    Ks = 0.5 * (K + K.T)
    try:
        lam, V = undamped_modes(M, Ks)  # [Pechgraber2025] Eq. (26): lambda M u = K u, V^T M V = I
    except np.linalg.LinAlgError as exc:
        raise ModelError(f"mass matrix is not positive definite ({exc})") from None
    refs = [_REFERENCE[n] for n in MODE_NAMES]
    C = np.array([[(r @ M @ V[:, j]) / math.sqrt(r @ M @ r) for j in range(3)] for r in refs])  # cosines
    best, best_score = None, -1.0
    for perm in itertools.permutations(range(3)):
        score = sum(C[i, perm[i]] ** 2 for i in range(3))
        if score > best_score:
            best, best_score = perm, score
    U = V[:, list(best)].copy()
    match = np.array([C[i, best[i]] for i in range(3)])
    U *= np.sign(match)[None, :]  # align signs with the reference shapes
    match = np.abs(match)
    if np.min(match) < 0.3:
        raise ModelError(f"mode shapes do not resemble yaw/pitch/translation (M-cosines {match.round(3).tolist()})")
    omega2 = lam[list(best)]
    Kd = U.T @ Ks @ U
    Dp = U.T @ D @ U  # [Pechgraber2025] Eq. (27): D' = U^T D U, not diagonal
    return ModalDecoupling(
        regime=str(getattr(model, "regime", "")),
        names=MODE_NAMES,
        U=U,
        omega2=np.asarray(omega2, dtype=float),
        D_prime=Dp,
        K_dec=Kd,
        W=W,
        M=M,
        shape_match=match,
    )


@dataclass(frozen=True, eq=False)
class TransformedPlant:
    """A plant seen through fixed transforms: a controller's decoupling applied to another plant.

    With ``nu = T_meas q_r`` and ``f_r^e = T_force f_dec`` the reduced model
    ``M q'' + D q' + K q = W f`` (Eq. (24)) reads, in the controller's
    coordinates,

        M~ nu'' + D~ nu' + K~ nu = f_dec,   X~ = (W T_force)^-1 X T_meas^-1,

    which is Eq. (27) (``M~ = I``, ``D~ = D'``, ``K~ = diag(omega_i^2)``) when the
    transforms are the plant's own modal ones. The attributes mirror
    :class:`ModalDecoupling` where the loop analysis reads them.

    Attributes
    ----------
    regime, names : str, tuple of str
        Friction regime and channel names, as in :class:`ModalDecoupling`.
    M_tilde, D_prime, K_dec : ndarray, shape (3, 3)
        ``M~`` [-], ``D~`` [1/s], ``K~`` [1/s^2] in the controller's coordinates.
    U_inv, force_transform : ndarray, shape (3, 3)
        The fixed transforms ``T_meas``, ``T_force``.
    U : ndarray, shape (3, 3)
        ``T_meas^-1`` (the shapes the controller assumes).
    M : ndarray, shape (3, 3)
        The plant's reduced mass matrix.
    """

    regime: str
    names: tuple
    M_tilde: np.ndarray
    D_prime: np.ndarray
    K_dec: np.ndarray
    U_inv: np.ndarray
    force_transform: np.ndarray
    U: np.ndarray
    M: np.ndarray

    @property
    def omega2(self) -> np.ndarray:
        """``diag(K~) / diag(M~)`` [1/s^2] (squared frequency of each diagonal channel)."""
        return np.diag(self.K_dec) / np.diag(self.M_tilde)

    @property
    def max_residual_coupling(self) -> float:
        """Largest off-diagonal ``|D~_ij| / sqrt(|D~_ii D~_jj|)`` [-]."""
        d = np.abs(np.diag(self.D_prime))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(self.D_prime) / np.sqrt(np.outer(d, d))
        np.fill_diagonal(r, 0.0)
        return float(np.nanmax(r))

    def channel_coefficients(self, i: int) -> tuple[float, float, float]:
        """``(M~_ii, D~_ii, K~_ii)``: the diagonal channel ``1 / (M~_ii s^2 + D~_ii s + K~_ii)``."""
        return float(self.M_tilde[i, i]), float(self.D_prime[i, i]), float(self.K_dec[i, i])

    def channel_response(self, i: int, f_hz) -> np.ndarray:
        """Diagonal channel ``1 / (M~_ii s^2 + D~_ii s + K~_ii)`` at ``f_hz`` [Hz]."""
        return channel_response(*self.channel_coefficients(i), f_hz)

    def channel_ss(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of the diagonal channel, state ``[nu_i, nu_i']``."""
        return channel_ss(*self.channel_coefficients(i))

    def plant_matrix(self, f_hz) -> np.ndarray:
        """Full coupled plant ``(s^2 M~ + s D~ + K~)^-1``, shape (nf, 3, 3)."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))[:, None, None]
        return np.linalg.inv(s * s * self.M_tilde + s * self.D_prime + self.K_dec)

    def statespace(self):
        """(A, B, C, D) of the coupled plant in nu: x = [nu, nu'], input f_dec, output nu."""
        n = 3
        Mi = np.linalg.inv(self.M_tilde)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ self.K_dec, -Mi @ self.D_prime]])
        B = np.vstack([np.zeros((n, n)), Mi])
        C = np.hstack([np.eye(n), np.zeros((n, n))])
        return A, B, C, np.zeros((n, n))


def transformed_plant(model, U_inv, force) -> "ModalDecoupling | TransformedPlant":
    """``model`` (``.M``, ``.D``, ``.K``, ``.W``, ``.regime``) seen through the transforms ``U_inv``, ``force``.

    ``nu = U_inv q_r`` and ``f_r^e = force f_dec`` give ``X~ = (W force)^-1 X U_inv^-1`` for
    ``X = M, D, K`` ([Pechgraber2025] Eq. (27) without re-decoupling). Returns the plant's own
    :func:`modal_decoupling` when the transforms are exactly its modal ones (the nominal loop
    table, unchanged), else a :class:`TransformedPlant`.

    Raises
    ------
    StageConfigError
        If a transform is not 3 x 3.
    """
    U_inv, force = np.asarray(U_inv, dtype=float), np.asarray(force, dtype=float)
    if U_inv.shape != (3, 3) or force.shape != (3, 3):
        raise StageConfigError(f"expected 3 x 3 transforms, received {U_inv.shape} and {force.shape}",
                               key="transforms")
    own = modal_decoupling(model)
    if np.array_equal(U_inv, own.U_inv) and np.array_equal(force, own.force_transform):
        return own
    left = np.linalg.inv(np.asarray(model.W, dtype=float) @ force)
    right = np.linalg.inv(U_inv)
    Mt, Dt, Kt = (left @ np.asarray(getattr(model, k), dtype=float) @ right for k in ("M", "D", "K"))
    return TransformedPlant(regime=own.regime, names=MODE_NAMES, M_tilde=Mt, D_prime=Dt, K_dec=Kt, U_inv=U_inv,
                            force_transform=force, U=right, M=np.asarray(model.M, dtype=float))


def channel_response(m: float, d: float, k: float, f_hz) -> np.ndarray:
    """One decoupled channel ``1 / (m s^2 + d s + k)`` at ``s = j 2 pi f``, ``f_hz`` [Hz] (Eq. (27)).

    A single frequency (the margin search refines point by point) is evaluated in plain
    complex arithmetic; the result has the shape of ``f_hz``.
    """
    f = np.asarray(f_hz, dtype=float)
    if f.size == 1:
        s = 2j * math.pi * float(f.flat[0])
        return np.full(f.shape, 1.0 / ((m * s + d) * s + k), dtype=complex)
    s = 2j * np.pi * f
    return 1.0 / ((m * s + d) * s + k)


def channel_ss(m: float, d: float, k: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of ``1 / (m s^2 + d s + k)`` with the state ``[nu_i, nu_i']``."""
    A = np.array([[0.0, 1.0], [-k / m, -d / m]])
    return A, np.array([[0.0], [1.0 / m]]), np.array([[1.0, 0.0]])


# ------------------------------------------------------------- cross-fade
def gamma(t, T: float) -> np.ndarray:
    """Minimum-jerk blend of [Pechgraber2025] Eq. (28), clipped to [0, 1].

    ``gamma = 6 tau^5 - 15 tau^4 + 10 tau^3`` with ``tau = t/T`` for
    ``t in [0, T]``; 0 before, 1 after.
    """
    T = float(T)
    if not (math.isfinite(T) and T > 0):
        raise StageConfigError(f"expected a positive transition time [s], received {T!r}", key="crossfade.T")
    tau = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))  # [Pechgraber2025] Eq. (28)


@dataclass(frozen=True)
class CrossFade:
    """Cross-fade between the stiction and sliding transforms (Fig. 7, Eq. (28)).

    Parameters
    ----------
    T : float
        Transition time [s]; the paper uses T = 1 s (Sec. 6.3).
    """

    T: float = 1.0

    def __post_init__(self) -> None:
        gamma(0.0, self.T)  # validates

    def weight_sliding(self, t, direction: str = "to_sliding") -> np.ndarray:
        """Weight of the sliding transform at time ``t`` [s] after the switch starts.

        ``direction="to_sliding"``: ``gamma(t)``; ``"to_stiction"``: ``1 - gamma(t)``
        (the roles of gamma and 1 - gamma exchanged, Sec. 5.2).
        """
        g = gamma(t, self.T)
        if direction == "to_sliding":
            return g
        if direction == "to_stiction":
            return 1.0 - g
        raise StageConfigError(f"expected direction 'to_sliding' or 'to_stiction', received {direction!r}",
                               key="direction")

    @staticmethod
    def blend(A_stiction, A_sliding, w_sliding) -> np.ndarray:
        """``(1 - w) A_stiction + w A_sliding``."""
        w = float(w_sliding)
        return (1.0 - w) * np.asarray(A_stiction) + w * np.asarray(A_sliding)

    def schedule(self, n: int = 11) -> dict:
        """Tabulated schedule (``t`` [s], ``w_sliding`` [-]) for export."""
        t = np.linspace(0.0, self.T, n)
        return {"T_s": self.T, "t_s": t.tolist(), "w_sliding": gamma(t, self.T).tolist(),
                "formula": "w = 6 tau^5 - 15 tau^4 + 10 tau^3, tau = t/T ([Pechgraber2025] Eq. (28)); "
                           "to stiction: w = 1 - gamma"}


@dataclass(frozen=True)
class BlendCheck:
    """Smallest singular value of the blended transforms over gamma in [0, 1]."""

    min_sv_measurement: float
    gamma_measurement: float
    min_sv_force: float
    gamma_force: float
    endpoint_sv_measurement: tuple
    endpoint_sv_force: tuple
    pair_cosines: tuple = ()
    """M-cosine ``u_i,stiction^T M u_i,sliding`` of each paired mode (yaw, pitch, translation) [-]:
    positive = signs aligned between the regimes; 1 = the same shape."""

    @property
    def invertible(self) -> bool:
        """Both blends stay well conditioned (min sv > 1e-3 of the endpoints' smaller one)."""
        return (self.min_sv_measurement > 1e-3 * min(self.endpoint_sv_measurement)
                and self.min_sv_force > 1e-3 * min(self.endpoint_sv_force))


def _min_sv(A0, A1, n=401):
    from scipy import optimize  # scipy.optimize takes ~0.5 s to import: loaded when used
    g = np.linspace(0.0, 1.0, n)
    sv = np.array([np.linalg.svd((1 - x) * A0 + x * A1, compute_uv=False)[-1] for x in g])
    i = int(np.argmin(sv))
    lo, hi = g[max(i - 1, 0)], g[min(i + 1, n - 1)]
    r = optimize.minimize_scalar(lambda x: np.linalg.svd((1 - x) * A0 + x * A1, compute_uv=False)[-1],
                                 bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    if r.fun < sv[i]:
        return float(r.fun), float(r.x)
    return float(sv[i]), float(g[i])


def blend_check(stiction: ModalDecoupling, sliding: ModalDecoupling) -> BlendCheck:
    """Smallest singular value over the whole blend of U^-1 and of W_r^-1 U^-T.

    The paper cross-fades the decoupling matrices linearly (Fig. 7); with a
    mode's sign flipped between regimes the blend passes through a singular
    matrix. This reports the minimum over gamma in [0, 1] (grid + refinement).
    """
    a0, a1 = stiction.U_inv, sliding.U_inv
    b0, b1 = stiction.force_transform, sliding.force_transform
    sm, gm = _min_sv(a0, a1)
    sf, gf = _min_sv(b0, b1)
    sv = lambda A: float(np.linalg.svd(A, compute_uv=False)[-1])  # noqa: E731
    cos = np.diag(stiction.U.T @ stiction.M @ sliding.U)  # both U are M-normalised (same M_r in both regimes)
    return BlendCheck(sm, gm, sf, gf, (sv(a0), sv(a1)), (sv(b0), sv(b1)), tuple(float(c) for c in cos))
