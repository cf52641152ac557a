"""Modal analysis and linearisation checks of the dual-stage platform ([Pechgraber2025] Secs. 3.3, 5.1).

- :func:`modal_analysis`: undamped modes of K u = lambda M u (Eq. (26)), mass
  normalised (U^T M U = I), natural frequencies, modal damping ratios
  D'_ii / (2 omega_i) with D' = U^T D U (Eq. (27); D' is not diagonal, its
  coupling is reported), the damped eigenvalues, and a name per mode from
  its shape (translation, yaw, pitch; for the full model also the carts);
- :func:`modes`: the table for the stiction, sliding and full models;
- :func:`fd_linearisation`: the nonlinear model of Eq. (21) linearised by
  central finite differences at any operating point (for checks and for the
  gravity-preloaded equilibrium);
- :func:`gravity_preload_effect`: the stiffness change from linearising about
  the equilibrium held by the gravity-preload forces instead of about q = 0
  with f = 0 (what the paper does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stagelab.dualstage.model import equations as _model
from stagelab.dualstage.model.linear import LinearModel, linear_matrices_from_vector, linear_model
from stagelab.dualstage.loader import load
from stagelab.dualstage.params import DualStage
from stagelab.linear.modes import modal_damping, natural_frequencies, undamped_eigenvalues, undamped_modes

__all__ = [
    "ModalResult",
    "modal_analysis",
    "modes",
    "fd_linearisation",
    "reduce_linearisation",
    "gravity_preload_effect",
    "linearisation_check",
]


@dataclass(frozen=True)
class ModalResult:
    """Modes of one linear model, ascending in frequency.

    Solved from the generalised eigenproblem K v = lambda M v of the model's
    matrices.

    Attributes
    ----------
    regime : str
        Model name.
    frequencies_hz : ndarray
        Undamped natural frequencies sqrt(lambda)/2 pi [Hz] (0 for rigid-body modes);
        a mode of negative stiffness (lambda < 0, statically unstable: it diverges
        as exp(sqrt(-lambda) t)) is reported as -sqrt(-lambda)/2 pi, so the values
        stay ascending with lambda and the sign flags the divergence.
    damping_ratio : ndarray
        Modal damping ratios D'_ii / (2 omega_i) [-] (NaN for rigid-body and
        negative-stiffness modes).
    shapes : ndarray
        Mass-normalised mode shapes U (columns), U^T M U = I, each signed so
        that its dominant physical coordinate is positive.
    names : tuple of str
        Name of each mode from its dominant motion.
    D_modal : ndarray
        U^T D U (its off-diagonal part is the coupling the decoupling leaves).
    eigenvalues : ndarray
        Eigenvalues of the damped state matrix [1/s], sorted by modulus.
    coords : tuple of str
        Coordinate names of the shapes.
    """

    regime: str
    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    names: tuple[str, ...]
    D_modal: np.ndarray
    eigenvalues: np.ndarray
    coords: tuple[str, ...]

    @property
    def damping_coupling(self) -> float:
        """Largest |D'_ij| / sqrt(D'_ii D'_jj) over i != j (0 if D' is diagonal)."""
        d = np.abs(np.diag(self.D_modal))
        n = len(d)
        worst = 0.0
        for i in range(n):
            for j in range(n):
                if i != j and d[i] > 0 and d[j] > 0:
                    worst = max(worst, abs(self.D_modal[i, j]) / np.sqrt(d[i] * d[j]))
        return worst

    def _pole_table(self) -> tuple[np.ndarray, np.ndarray]:
        ev = self.eigenvalues
        scale = max(float(np.abs(ev).max()), 1.0)
        rows = []
        for lam in ev:
            if lam.imag < 0:  # one pole of each complex-conjugate pair
                continue
            wn = abs(lam)
            # a double rigid-body pole splits by ~sqrt(eps) |A|^(1/2): round-off, not a pole of its own
            rows.append((0.0, np.nan) if wn < 1e-6 * scale else (wn / (2 * np.pi), -lam.real / wn))
        rows.sort(key=lambda r: r[0])
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])

    @property
    def pole_frequencies_hz(self) -> np.ndarray:
        """Natural frequencies |lambda|/2 pi of the damped poles [Hz], one per conjugate pair or real pole, ascending.

        These are what python-control's ``damp`` reports for the state-space model. With the
        non-proportional damping of Eq. (27) they differ from the undamped :attr:`frequencies_hz`
        (Eq. (26)) by the damping coupling; a real pole (e.g. the sliding translation on the
        viscous cart friction) has no undamped counterpart.
        """
        return self._pole_table()[0]

    @property
    def pole_damping_ratio(self) -> np.ndarray:
        """Damping ratios -Re(lambda)/|lambda| of the poles of :attr:`pole_frequencies_hz` [-] (NaN at 0)."""
        return self._pole_table()[1]

    @property
    def negative_stiffness(self) -> tuple[str, ...]:
        """Names of the modes with negative stiffness (statically unstable, ``frequencies_hz < 0``)."""
        return tuple(n for n, f in zip(self.names, self.frequencies_hz) if f < 0)

    def is_stable(self) -> bool:
        """All damped eigenvalues strictly in the left half-plane."""
        return bool(np.all(self.eigenvalues.real < 0))

    @property
    def stability(self) -> str:
        """``"stable"``, ``"marginal"`` (rigid-body modes, else stable) or ``"unstable"``."""
        ev = self.eigenvalues
        scale = max(np.abs(ev).max(), 1.0)
        if np.all(ev.real < 0):
            return "stable"
        if np.all(ev.real < 1e-9 * scale):
            return "marginal"
        return "unstable"


def _physical_basis(coords: tuple[str, ...], B: float) -> tuple[np.ndarray, tuple[str, ...]]:
    """T with q = T x for physical motions x; names of x."""
    if len(coords) == 3:
        # x = [t, psi, theta]: y1 = t + B psi/2, y2 = t - B psi/2
        T = np.array([[1.0, B / 2, 0.0], [1.0, -B / 2, 0.0], [0.0, 0.0, 1.0]])
        return T, ("translation", "yaw", "pitch")
    # x = [t, psi, theta, r_s, r_a]; r = yc - y (cart relative to the crossbar)
    T = np.array([
        [1.0, B / 2, 0.0, 0.0, 0.0],
        [1.0, B / 2, 0.0, 1.0, 1.0],
        [1.0, -B / 2, 0.0, 0.0, 0.0],
        [1.0, -B / 2, 0.0, 1.0, -1.0],
        [0.0, 0.0, 1.0, 0.0, 0.0],
    ])
    return T, ("translation", "yaw", "pitch", "carts in phase", "carts anti-phase")


def _name_modes(U: np.ndarray, M: np.ndarray, coords, B: float):
    T, labels = _physical_basis(tuple(coords), B)
    X = np.linalg.solve(T, U)
    Mx = T.T @ M @ T
    frac = (X ** 2) * np.diag(Mx)[:, None]
    frac = frac / frac.sum(axis=0, keepdims=True)
    n = U.shape[1]
    names = [""] * n
    free_modes, free_labels = set(range(n)), set(range(len(labels)))
    # greedy unique assignment by the largest energy fraction
    while free_modes:
        best = max(((frac[k, i], i, k) for i in free_modes for k in free_labels), default=None)
        _, i, k = best
        names[i] = labels[k]
        free_modes.discard(i)
        free_labels.discard(k)
    signs = np.sign(X[np.argmax(np.abs(X), axis=0), np.arange(n)])
    signs[signs == 0] = 1.0
    return tuple(names), signs


def modal_analysis(lm: LinearModel, B: float | None = None) -> ModalResult:
    """Modes of a linear model ([Pechgraber2025] Eqs. (26)-(27)).

    Parameters
    ----------
    lm : LinearModel
        From :func:`~stagelab.dualstage.model.linear.linear_model`.
    B : float, optional
        Cart spacing [m] used to name the modes (default: read from the stage).

    Returns
    -------
    ModalResult
    """
    M, K, D = lm.M, lm.K, lm.D
    lam, U = undamped_modes(M, K)  # [Pechgraber2025] Eq. (26)
    # signed: a negative eigenvalue is a negative-stiffness (divergent) mode; rigid-body modes at 0
    w = natural_frequencies(lam)
    if B is None:
        B = load(lm.stage).B if lm.stage else 0.562
    names, signs = _name_modes(U, M, lm.coords, B)
    U = U * signs
    Dm, zeta = modal_damping(U, D, w)  # [Pechgraber2025] Eq. (27)
    ev = lm.eigenvalues()
    ev = ev[np.lexsort((ev.imag, np.abs(ev)))]
    return ModalResult(lm.regime, w / (2 * np.pi), zeta, U, names, Dm, ev, tuple(lm.coords))


def modes(stage, *, cart_mass: bool = False, r_v: float | None = None,
          regimes: tuple[str, ...] = ("stiction", "sliding", "full")) -> dict[str, ModalResult]:
    """Modal tables of the stiction, sliding and full (free carts, no friction) models.

    ``regimes`` may also include ``"presliding"`` (carts on the linearised LuGre bristles).
    """
    stage = load(stage)
    out = {}
    for regime in regimes:
        lm = linear_model(stage, regime, cart_mass=cart_mass, r_v=r_v)
        out[regime] = modal_analysis(lm, B=stage.B)
    return out


def fd_linearisation(p, q0=None, qd0=None, f_act=(0.0, 0.0, 0.0), f_fric=(0.0, 0.0), h: float = 1e-6):
    """Linearise Eq. (21) numerically (central differences) at (q0, qd0, f).

    With r(q, q') = C(q, q') q' + N(q, q') - W(q) f the linearisation is
    M(q0) dq'' + D dq' + K dq = W(q0) df with K = dr/dq, D = dr/dq'.

    Parameters
    ----------
    p : DualStage or ndarray
        Parameters.
    q0, qd0 : array_like, shape (5,), optional
        Operating point (default rest, 0).
    f_act, f_fric : array_like
        Forces held at the operating point [N].
    h : float
        Difference step [m, rad, m/s, rad/s].

    Returns
    -------
    M, D, K, W : ndarray
        5x5 each (W columns F_a, F_b, F_c, F_r1, F_r2).
    """
    v = _model.as_vector(p)
    q0 = np.zeros(5) if q0 is None else np.asarray(q0, float)
    qd0 = np.zeros(5) if qd0 is None else np.asarray(qd0, float)

    def r(q, qd):
        return _model.nonlinear_forces(v, q, qd) - _model.generalized_forces(v, q, f_act, f_fric)

    K = np.empty((5, 5))
    D = np.empty((5, 5))
    for j in range(5):
        e = np.zeros(5)
        e[j] = h
        K[:, j] = (r(q0 + e, qd0) - r(q0 - e, qd0)) / (2 * h)
        D[:, j] = (r(q0, qd0 + e) - r(q0, qd0 - e)) / (2 * h)
    return _model.mass_matrix(v, q0), D, K, _model.input_matrix(v, q0)


def reduce_linearisation(M, D, K, W, regime: str, *, r_v: float = 0.0, cart_mass: bool = False, m_c: float = 0.0):
    """Reduce 5-coordinate linear matrices to a regime ([Pechgraber2025] Sec. 3.3).

    ``"stiction"`` keeps (y1, y2, theta); ``"sliding"`` projects with yc_i = y_i
    (G^T X G), adds r_v to the y1, y2 damping and removes the cart mass
    unless ``cart_mass`` (``m_c`` is then needed to remove it).
    """
    if regime == "stiction":
        idx = [0, 2, 4]
        return M[np.ix_(idx, idx)], D[np.ix_(idx, idx)], K[np.ix_(idx, idx)], W[np.ix_(idx, [0, 1, 2])]
    if regime != "sliding":
        raise ValueError(f"unknown regime {regime!r}; expected 'stiction' or 'sliding'")
    G = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    Mr = G.T @ M @ G
    if not cart_mass:
        Mr = Mr - m_c * np.diag([1.0, 1.0, 0.0])
    Dr = G.T @ D @ G + r_v * np.diag([1.0, 1.0, 0.0])
    return Mr, Dr, G.T @ K @ G, G.T @ W[:, :3]


def gravity_preload_effect(stage) -> dict:
    """Gravity preload on theta and its effect on the stiction model.

    The paper linearises about q = 0 with f = 0, which is not an equilibrium:
    the centre of mass is off the theta axis (y_g), so gravity exerts
    m_p g y_g on theta and the actuators must hold the preload f0
    (:func:`stagelab.dualstage.model.equations.gravity_preload`). Linearised about that
    equilibrium the forces f0 add a (small) load stiffness -d(W(q) f0)/dq.

    Returns
    -------
    dict
        ``torque`` [N m], ``f0`` [N] (F_a, F_b, F_c), ``K_preloaded`` (3x3 stiction K
        about the held equilibrium), ``dK`` (its difference to K at f = 0),
        ``frequencies_hz`` {"unloaded", "preloaded"} of the stiction model.
    """
    stage = load(stage)
    f0, torque = _model.gravity_preload(stage)
    M0, D0, K0, W0 = fd_linearisation(stage, f_act=(0.0, 0.0, 0.0))
    M1, D1, K1, W1 = fd_linearisation(stage, f_act=f0)
    Ms, _, Ks0, _ = reduce_linearisation(M0, D0, K0, W0, "stiction")
    _, _, Ks1, _ = reduce_linearisation(M1, D1, K1, W1, "stiction")
    f_un = np.sqrt(np.clip(undamped_eigenvalues(Ms, Ks0), 0, None)) / (2 * np.pi)
    f_pre = np.sqrt(np.clip(undamped_eigenvalues(Ms, Ks1), 0, None)) / (2 * np.pi)
    return {"torque": torque, "f0": f0, "K_preloaded": Ks1, "dK": Ks1 - Ks0,
            "frequencies_hz": {"unloaded": np.sort(f_un), "preloaded": np.sort(f_pre)}}


def linearisation_check(stage, h: float = 1e-6) -> dict[str, float]:
    """Largest relative difference, per regime, between the finite-difference
    linearisation of the nonlinear model (Eq. (21)) and the symbolic linear
    models (Eqs. (23)-(25)); entries below 1e-9 of their matrix's largest
    entry are compared absolutely.

    Returns
    -------
    dict
        ``{"stiction": err, "sliding": err, "full": err}`` [-].
    """
    stage = load(stage)
    p = stage.param_vector()
    M5, D5, K5, W5 = fd_linearisation(p, h=h)
    rv = stage.friction.r_v
    out = {}
    for regime in ("stiction", "sliding", "full"):
        got = (M5, D5, K5, W5) if regime == "full" else reduce_linearisation(
            M5, D5, K5, W5, regime, r_v=rv, m_c=stage.m_c)
        want = linear_matrices_from_vector(p, regime, r_v=rv)
        worst = 0.0
        for a, b in zip(got, want):
            floor = 1e-9 * np.abs(b).max()
            worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), floor))))
        out[regime] = worst
    return out
