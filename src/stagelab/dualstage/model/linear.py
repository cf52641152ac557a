"""Reduced linear models of the dual-stage platform, [Pechgraber2025] Eqs. (23)-(25).

    M_r q_r'' + D q_r' + K q_r = W_r f_r,   q_r = [y1, y2, theta],  f_r = [F_a, F_b, F_c]

Both regimes are *derived* by linearising the nonlinear model of Eq. (21) at
rest (SymPy, :mod:`stagelab.dualstage.model.derive`), not typed in:

- ``"stiction"``: carts fixed (yc1 = yc2 = const), the rows/columns of
  (y1, y2, theta) of the linearised 5-coordinate model;
- ``"sliding"``: carts follow the crossbar (yc_i = y_i, q = G q_r,
  M_r = G^T M G, K = G^T K G, D = G^T D G), plus the viscous cart friction
  r_v of Eq. (22); the cart mass is optional (``cart_mass=True``; the paper
  neglects it);
- ``"full"``: the 5-coordinate model linearised with free carts and no friction;
- ``"presliding"``: the 5-coordinate model with each cart held by the dynamic
  LuGre bristles linearised at rest (z = v = 0: dz/dt = v, so the friction is
  F_r = sigma0 yc + (sigma1 + r_v) yc'); the stiction model is its limit
  sigma0 -> infinity.

:func:`linear_matrices_from_vector` evaluates the generated code from a
parameter vector (fast, no SymPy, dtype preserved so complex-step
differentiation works); :func:`paper_matrices` gives the matrices as printed
in the paper (transcription) for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stagelab.dualstage.model import _generated as _g
from stagelab.dualstage.model._generated import PARAM_NAMES
from stagelab.dualstage.loader import load
from stagelab.dualstage.params import IDENT_PARAM_NAMES, DualStage
from stagelab.linear.state_space import position_output, second_order_state_space

__all__ = [
    "REGIMES",
    "LinearModel",
    "linear_model",
    "linear_matrices_from_vector",
    "stiction_matrices",
    "param_vector",
    "paper_matrices",
    "matrix_entry_unit",
]

REGIMES = ("stiction", "sliding", "full", "presliding")

_IDENT_INDEX = np.array([PARAM_NAMES.index(n) for n in IDENT_PARAM_NAMES])

_REDUCED_COORDS = ("y1", "y2", "theta")
_FULL_COORDS = ("y1", "yc1", "y2", "yc2", "theta")
_INPUTS = ("F_a", "F_b", "F_c")

#: SI unit of an entry of M, K, D (Eq. (23)) and W_r (Eq. (24)) by (row, column) kind: "l" a length
#: coordinate or a force input, "a" an angle (theta).
_ENTRY_UNITS = {
    "M": {("l", "l"): "kg", ("l", "a"): "kg m", ("a", "l"): "kg m", ("a", "a"): "kg m^2"},
    "K": {("l", "l"): "N/m", ("l", "a"): "N/rad", ("a", "l"): "N", ("a", "a"): "N m/rad"},
    "D": {("l", "l"): "N s/m", ("l", "a"): "N s/rad", ("a", "l"): "N s", ("a", "a"): "N m s/rad"},
    "W": {("l", "l"): "-", ("l", "a"): "-", ("a", "l"): "m", ("a", "a"): "m"},
}


def matrix_entry_unit(matrix: str, row: str, column: str) -> str:
    """The SI unit of one entry of the model's matrices.

    Parameters
    ----------
    matrix : {"M", "K", "D", "W"}
        Mass, stiffness, damping matrix (Eq. (23)) or input matrix W_r (Eq. (24)).
    row, column : str
        Coordinate names (``y1``, ``yc1``, ``theta``) or, for W's columns, inputs (``F_a``).

    Returns
    -------
    str
        E.g. ``"kg m"`` for M[y1, theta]; ``"-"`` for a dimensionless entry.
    """
    def kind(name: str) -> str:
        return "a" if name.startswith("theta") else "l"

    return _ENTRY_UNITS[matrix.upper()[0]][kind(row), kind(column)]


def linear_matrices_from_vector(p, regime: str = "stiction", *, r_v: float = 0.0, cart_mass: bool = False):
    """Linear-model matrices (M, D, K, W) from a parameter vector (generated code).

    Parameters
    ----------
    p : array_like, shape (20,)
        Parameters in the order of :data:`PARAM_NAMES` [SI]. Real or complex
        (complex-step sensitivities); the result has the same dtype.
    regime : {"stiction", "sliding", "full"}
        See the module docstring.
    r_v : float
        Viscous cart friction of the sliding model [N s/m].
    cart_mass : bool
        Include the cart mass m_c in the sliding model.

    Returns
    -------
    M, D, K, W : ndarray
        3x3 each ([Pechgraber2025] Eqs. (23)-(25)); for ``"full"`` 5x5, W 5x5
        (columns F_a, F_b, F_c, F_r1, F_r2).
    """
    p = np.asarray(p)
    dtype = np.result_type(float, p.dtype, np.asarray(r_v).dtype)
    if regime == "full":
        n, m = 5, 5
    elif regime in ("stiction", "sliding"):
        n, m = 3, 3
    else:
        raise ValueError(f"unknown regime {regime!r}; expected 'stiction', 'sliding' or 'full' "
                         "(for 'presliding' use linear_model)")
    M = np.zeros((n, n), dtype)
    D = np.zeros((n, n), dtype)
    K = np.zeros((n, n), dtype)
    W = np.zeros((n, m), dtype)
    if regime == "stiction":
        _g.linear_stiction(p, M, D, K, W)
    elif regime == "sliding":
        _g.linear_sliding(p, r_v, 1.0 if cart_mass else 0.0, M, D, K, W)
    else:
        _g.linear_full(p, M, D, K, W)
    return M, D, K, W


def param_vector(stage, **overrides: float) -> np.ndarray:
    """The parameter vector of ``stage`` (order :data:`PARAM_NAMES`) with some entries replaced."""
    v = stage.param_vector() if hasattr(stage, "param_vector") else np.array(stage, dtype=float)
    for k, val in overrides.items():
        if k not in PARAM_NAMES:
            raise KeyError(f"unknown parameter {k!r}; expected one of {', '.join(PARAM_NAMES)}")
        v[PARAM_NAMES.index(k)] = val
    return v


def stiction_matrices(theta, base) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stiction model (M, D, K, W) for identification parameters ``theta``.

    Parameters
    ----------
    theta : array_like, shape (12,)
        Values of :data:`IDENT_PARAM_NAMES` (m_p, J_xx, J_zz, x_g, y_g, z_g,
        k1, k2, k3, d1, d2, d3) [SI]; real or complex.
    base : array_like, shape (20,)
        Full parameter vector supplying geometry and g (e.g. ``stage.param_vector()``).
    """
    theta = np.asarray(theta)
    p = np.array(base, dtype=np.result_type(float, theta.dtype))
    p[_IDENT_INDEX] = theta
    return linear_matrices_from_vector(p, "stiction")


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear mechanical model M q'' + D q' + K q = W f ([Pechgraber2025] Eq. (23)).

    One friction regime of the platform; its state-space form is derived from
    these same matrices.

    Attributes
    ----------
    regime : str
        ``"stiction"``, ``"sliding"`` or ``"full"``.
    M, D, K : ndarray
        Mass [kg, kg m, kg m^2], damping and stiffness matrices (SI).
    W : ndarray
        Input matrix, generalized forces per actuator force.
    coords : tuple of str
        Coordinate names.
    inputs : tuple of str
        Input names.
    stage : str
        Name of the stage it was built from.
    """

    regime: str
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    W: np.ndarray
    coords: tuple[str, ...] = _REDUCED_COORDS
    inputs: tuple[str, ...] = _INPUTS
    stage: str = ""
    options: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        n = len(self.coords)
        for name in ("M", "D", "K"):
            X = np.asarray(getattr(self, name), dtype=float)
            if X.shape != (n, n):
                raise ValueError(f"{name} has shape {X.shape} but should be ({n}, {n}) for coordinates {self.coords}")
            object.__setattr__(self, name, X)
        W = np.asarray(self.W, dtype=float)
        if W.shape != (n, len(self.inputs)):
            raise ValueError(f"W has shape {W.shape} but should be ({n}, {len(self.inputs)})")
        object.__setattr__(self, "W", W)

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of x = [q, q'], y = q."""
        n = self.M.shape[0]
        A, B = second_order_state_space(self.M, self.D, self.K, self.W)
        return A, B, position_output(np.eye(n)), np.zeros((n, self.W.shape[1]))

    def to_statespace(self):
        """python-control ``StateSpace`` with named inputs (F_a, F_b, F_c) and outputs (y1, y2, theta)."""
        import control

        A, B, C, D = self.state_matrices()
        states = [*self.coords, *(f"{c}_dot" for c in self.coords)]
        return control.ss(A, B, C, D, inputs=list(self.inputs), outputs=list(self.coords), states=states,
                          name=f"dualstage_{self.regime}")

    def static_deflection(self, f) -> np.ndarray:
        """Static response q = K^-1 W f to constant forces ``f`` [N] -> [m, rad]."""
        return np.linalg.solve(self.K, self.W @ np.asarray(f, dtype=float))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the state matrix [1/s]."""
        return np.linalg.eigvals(self.state_matrices()[0])

    def is_stable(self) -> bool:
        """All eigenvalues in the open left half-plane (zeros count as not stable)."""
        return bool(np.all(self.eigenvalues().real < 0))


def _stage_friction_rv(stage) -> float:
    fr = getattr(stage, "friction", None)
    return float(fr.r_v) if fr is not None else 0.0


def linear_model(stage, regime: str = "stiction", *, cart_mass: bool = False, r_v: float | None = None,
                 inputs: str = "actuators") -> LinearModel:
    """Reduced linear model of a dual-stage platform, [Pechgraber2025] Eqs. (23)-(25).

    Parameters
    ----------
    stage : DualStage, str or Path
        A :class:`~stagelab.dualstage.params.DualStage` or a stage to load (``"pechgraber2025"``).
    regime : {"stiction", "sliding", "full", "presliding"}
        Friction regime (``"full"``: 5 coordinates, free carts, no friction;
        ``"presliding"``: 5 coordinates, carts on the linearised LuGre bristles).
    cart_mass : bool
        Sliding model: include the cart masses (the paper neglects them).
    r_v : float, optional
        Sliding model: viscous cart friction [N s/m]; default the stage's ``friction.r_v``.
    inputs : {"actuators", "all"}
        ``"full"``/``"presliding"`` only: ``"all"`` keeps the friction inputs F_r1, F_r2 as well.

    Returns
    -------
    LinearModel
    """
    if regime not in REGIMES:
        raise ValueError(f"unknown regime {regime!r}; expected one of {', '.join(REGIMES)}")
    stage = load(stage)
    rv = _stage_friction_rv(stage) if r_v is None else float(r_v)
    base = "full" if regime == "presliding" else regime
    M, D, K, W = linear_matrices_from_vector(stage.param_vector(), base, r_v=rv, cart_mass=cart_mass)
    if regime == "presliding":
        # LuGre at rest: F_ri = sigma0 z_i + sigma1 z_i' + r_v yc_i', z_i = yc_i; enters through W's -e_yci
        fr = stage.friction
        for i in (1, 3):
            K[i, i] += fr.sigma0
            D[i, i] += fr.sigma1 + rv
    if regime in ("full", "presliding"):
        names = ("F_a", "F_b", "F_c", "F_r1", "F_r2")
        if inputs == "actuators":
            W, names = W[:, :3], _INPUTS
        opts = {"sigma0": stage.friction.sigma0, "sigma1": stage.friction.sigma1, "r_v": rv} \
            if regime == "presliding" else {}
        return LinearModel(regime, M, D, K, W, _FULL_COORDS, names, stage.name, opts)
    opts = {"cart_mass": cart_mass, "r_v": rv} if regime == "sliding" else {}
    return LinearModel(regime, M, D, K, W, _REDUCED_COORDS, _INPUTS, stage.name, opts)


def paper_matrices(stage) -> dict[str, np.ndarray]:
    """The matrices of [Pechgraber2025] Eqs. (23)-(25) *as printed* (transcription), evaluated.

    Entries the print leaves out are NaN. Keys and what they are:

    - ``"M_r"``: the columns m1, m2, m3 (m1[1] has the m_p term with the wrong sign;
      M22 and M33 are missing; m2[2] has B + 2 x_g where M23 has B - 2 x_g);
    - ``"K_sl"``: the first matrix labelled K^sl (K22 = -2 k2/B^2 printed; third row missing);
    - ``"D_st"``: the matrix labelled D^sl containing d1, which is the stiction damping;
    - ``"K_st"``: the matrix with k1 (labelled D^sl / K^sl in the transcription), i.e. the
      stiction stiffness (K31 printed -m_p x_g g/B; K33 missing);
    - ``"W_r"``: Eq. (24).

    See docs/errata.md for the derived expressions.
    """
    stage = load(stage)
    s = stage
    B, mp, xg, yg, zg, Jzz, g = s.B, s.m_p, s.x_g, s.y_g, s.z_g, s.J_zz, s.g
    nan = math.nan
    m1 = [(mp * (B**2 + 4 * B * xg + 4 * xg**2 + 4 * yg**2) + 4 * Jzz) / (4 * B**2),
          (-mp * (B**2 - 4 * xg**2 - 4 * yg**2) - 4 * Jzz) / (4 * B**2),
          -mp * zg * (B + 2 * xg) / (2 * B)]
    m2 = [(mp * (B**2 - 4 * xg**2 - 4 * yg**2) - 4 * Jzz) / (4 * B**2),
          nan,
          -mp * zg * (B + 2 * xg) / (2 * B)]
    m3 = [-mp * zg * (B + 2 * xg) / (2 * B),
          -mp * zg * (B - 2 * xg) / (2 * B),
          nan]
    e2 = 2 * s.k2 / B**2
    gx = mp * xg * g / B
    K_sl = [[e2, -e2, gx], [-e2, -e2, -gx], [nan, nan, nan]]
    e4 = 4 * s.d2 / B**2
    D_st = [[s.d1 + e4, -e4, 0.0], [-e4, s.d1 + e4, 0.0], [0.0, 0.0, s.d3]]
    K_st = [[s.k1 + e2, -e2, gx], [-e2, s.k1 + e2, -gx], [-gx, -gx, nan]]
    a, b, c = s.a, s.b, s.c
    W_r = [[(a + B) / (2 * B), 0.5, (-a + B) / (2 * B)],
           [(-a + B) / (2 * B), 0.5, (a + B) / (2 * B)],
           [-c, -c - b, -c]]
    return {
        "M_r": np.array([m1, m2, m3]).T,
        "K_sl": np.array(K_sl),
        "D_st": np.array(D_st),
        "K_st": np.array(K_st),
        "W_r": np.array(W_r),
    }
