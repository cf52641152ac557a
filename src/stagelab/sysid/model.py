"""A parametrised linear second-order MIMO model for grey-box identification.

    M(p) q'' + D(p) q' + K(p) q = W(p) u,   y = C q

:class:`GreyBoxModel` holds the matrix function of the parameter vector ``p``
(complex-safe, so that :func:`derivatives` differentiates it by the complex
step), the output matrix and the names and units; :func:`simulate_outputs`
simulates it exactly at the sample times (zero-order hold). Any second-order
model fits: the dual-stage stiction model ([Pechgraber2025] Eq. (23)) is one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from stagelab.errors import ModelError, StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.linear.state_space import position_output, second_order_state_space
from stagelab.sysid._lsim import lsim

__all__ = ["GreyBoxModel", "MatrixFunction", "derivatives", "simulate_outputs", "simulate_states"]


MatrixFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class GreyBoxModel:
    """A parametrised linear second-order MIMO model, ``M(p) q'' + D(p) q' + K(p) q = W(p) u``, ``y = C q``.

    Parameters
    ----------
    names : tuple of str
        Names of the parameter vector ``p`` (all of them, free or fixed).
    nominal : ndarray
        Nominal (stage-file) values of ``p`` [SI].
    matrices : callable
        ``matrices(p) -> (M, D, K, W)``; must accept a complex ``p`` (complex-step
        derivatives) and return arrays of its dtype.
    output_matrix : ndarray, shape (n_out, n_q)
        ``C``: the measured outputs in terms of the coordinates.
    input_names, output_names : tuple of str
    units : mapping of str to str
        SI unit of each parameter (for reports).
    positive : frozenset of str
        Parameters bounded below by 0 in the fits.
    bounds : mapping of str to (float, float), optional
        Admissible range [SI] of parameters (e.g. from the stage file's
        parameter table); a start value outside it, or at 0 for a ``positive``
        one, is refused before a fit starts.
    label : str
        What the model is (for reports), e.g. ``"[Pechgraber2025] Eq. (23), stiction regime"``.
    candidates : tuple of str
        The parameters a fit frees by default (e.g. those the paper identifies);
        empty: the user names them.
    candidates_source : str
        Where ``candidates`` come from, for messages (``"the parameters [Pechgraber2025] Sec. 4 identifies"``).
    record_check : callable, optional
        ``record_check(record) -> list of str``: warnings when a record lies
        outside the model's validity (e.g. carts that moved under a
        stiction-regime model).
    combinations : mapping of str to (callable, str), optional
        Functions of ``p`` (complex-safe) that stay identifiable when some of
        their ingredients are not, with their SI unit, e.g.
        ``{"J_xx + m_p*y_g**2": (f, "kg*m**2")}``. Only for reporting: a fit
        gives the value and standard error of each combination that involves a
        parameter the data could not determine (which ones is decided from the
        Jacobian, not from this mapping).

    Raises
    ------
    ModelError
        If the matrices have inconsistent shapes or M is singular at the nominal values.
    """

    names: tuple[str, ...]
    nominal: np.ndarray
    matrices: MatrixFunction
    output_matrix: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    units: Mapping[str, str] = field(default_factory=dict)
    positive: frozenset[str] = frozenset()
    label: str = ""
    combinations: Mapping[str, tuple[Callable[[np.ndarray], Any], str]] = field(default_factory=dict)
    candidates: tuple[str, ...] = ()
    candidates_source: str = ""
    record_check: Callable[[Any], list[str]] | None = None
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nominal = np.asarray(self.nominal, dtype=float)
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "candidates", tuple(self.candidates))
        C = np.atleast_2d(np.asarray(self.output_matrix, dtype=float))
        object.__setattr__(self, "output_matrix", C)
        if nominal.shape != (len(self.names),):
            raise ModelError(f"nominal has shape {nominal.shape}, expected ({len(self.names)},) for the names {self.names}")
        if len(set(self.names)) != len(self.names):
            raise ModelError(f"parameter names repeat: {self.names}")
        M, D, K, W = self.matrices(nominal)
        n = M.shape[0]
        if M.shape != (n, n) or D.shape != (n, n) or K.shape != (n, n) or W.shape[0] != n:
            raise ModelError(f"inconsistent shapes M {M.shape}, D {D.shape}, K {K.shape}, W {W.shape}")
        if C.shape[1] != n:
            raise ModelError(f"output_matrix has shape {C.shape}, expected (n_out, {n})")
        if len(self.input_names) != W.shape[1] or len(self.output_names) != C.shape[0]:
            raise ModelError(
                f"{len(self.input_names)} input names for {W.shape[1]} inputs, {len(self.output_names)} output names for {C.shape[0]} outputs"
            )
        if any(c not in self.names for c in self.candidates):
            raise ModelError(f"candidates {self.candidates} are not all among the parameters {self.names}")
        if np.linalg.cond(M) > 1e12:
            raise ModelError("the mass matrix is singular at the nominal parameters")

    @property
    def n_q(self) -> int:
        """Number of coordinates."""
        return int(self.output_matrix.shape[1])

    @property
    def n_in(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def n_out(self) -> int:
        """Number of outputs."""
        return len(self.output_names)

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in the vector."""
        try:
            return self.names.index(name)
        except ValueError:
            raise StageConfigError(f"unknown parameter {name!r}; the model has {', '.join(self.names)}", name) from None

    def vector(self, values: Mapping[str, float] | None = None, base: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector with ``values`` (by name) replacing ``base`` (default: nominal)."""
        p = np.array(self.nominal if base is None else base, dtype=float)
        for name, v in (values or {}).items():
            p[self.index(name)] = float(v)
        return p

    def values(self, p: np.ndarray | None = None) -> dict[str, float]:
        """``{name: value}`` of ``p`` (default: nominal)."""
        p = self.nominal if p is None else p
        return {n: float(v) for n, v in zip(self.names, p)}

    def unit(self, name: str) -> str:
        """SI unit of parameter ``name`` ("" if unknown)."""
        return str(self.units.get(name, ""))

    def state_space(self, p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous ``(A, B, Cx)`` with state ``x = [q, q']``."""
        M, D, K, W = (np.asarray(a, dtype=float) for a in self.matrices(self.nominal if p is None else p))
        A, B = second_order_state_space(M, D, K, W)
        return A, B, self._cx()

    def _cx(self) -> np.ndarray:
        return position_output(self.output_matrix)


def derivatives(model: GreyBoxModel, p: np.ndarray, idx: Sequence[int]):
    """M, D, K, W at p and their derivatives w.r.t. p[idx] by the complex step (exact to rounding).

    Returns
    -------
    mats : tuple of ndarray
        ``(M, D, K, W)`` at ``p``.
    dmats : tuple of lists of ndarray
        ``(dM, dD, dK, dW)``, one entry per index of ``idx``.
    """
    M, D, K, W = (np.asarray(a, dtype=float) for a in model.matrices(p))
    dM, dD, dK, dW = [], [], [], []
    for j in idx:
        h = 1e-30 * max(abs(p[j]), 1e-12)
        pc = p.astype(complex)
        pc[j] += 1j * h
        mats = model.matrices(pc)
        for store, mat in zip((dM, dD, dK, dW), mats):
            store.append(np.imag(np.asarray(mat, dtype=complex)) / h)
    return (M, D, K, W), (dM, dD, dK, dW)


def simulate_outputs(
    model: GreyBoxModel,
    u: np.ndarray,
    dt: float,
    values: Mapping[str, float] | np.ndarray | None = None,
    x0: np.ndarray | None = None,
) -> np.ndarray:
    """Simulate the model exactly (ZOH, inputs held) at the sample times.

    Parameters
    ----------
    model : GreyBoxModel
    u : ndarray, shape (N, n_in)
        Inputs [N], held over each sample interval.
    dt : float
        Sample time [s].
    values : mapping or ndarray, optional
        Parameter values by name (over the nominal) or a full vector.
    x0 : ndarray, optional
        Initial state ``[q, q']`` (default: rest at 0).

    Returns
    -------
    ndarray, shape (N, n_out)
        Outputs at t_k = t_0 + k dt [SI].
    """
    return simulate_states(model, u, dt, values, x0) @ model._cx().T


def simulate_states(model: GreyBoxModel, u: np.ndarray, dt: float,
                    values: Mapping[str, float] | np.ndarray | None = None, x0: np.ndarray | None = None) -> np.ndarray:
    """The states ``x = [q, q']`` at the sample times, shape (N, 2 n_q); see :func:`simulate_outputs`."""
    p = values if isinstance(values, np.ndarray) else model.vector(values)
    A, B, _ = model.state_space(p)
    Ad, Bd = zoh(A, B, dt)
    x0 = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float)
    # contiguous Ad, Bd (zoh returns views): lsim compiles one signature for every caller
    return lsim(np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), np.ascontiguousarray(u, dtype=float), x0)
