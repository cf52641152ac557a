"""Grey-box identification of the dual-stage parameters ([Pechgraber2025] Section 4).

The paper fits the physical parameters of the stiction-regime model
(Eq. (23): M_r q'' + D q' + K q = W_r f, carts held by stiction) to
step-response measurements (Fig. 6) with MATLAB's ``greyest``; geometry is
fixed from CAD. This module is the Python counterpart, in two domains:

**Time domain** (:func:`fit_time_domain`). The model is simulated *exactly*
at the record's sample times: zero-order-hold discretisation of

    x' = A(p) x + B(p) u,  x = [q, q'],  A = [[0, I], [-M^-1 K, -M^-1 D]],  B = [[0], [M^-1 W]]

by the matrix exponential (Van Loan's block form, which gives the exact
parameter derivatives of Ad, Bd as well),

    expm([[A, 0, B], [dA, A, dB], [0, 0, 0]] dt) = [[Ad, 0, Bd], [dAd, Ad, dBd], [0, 0, I]],

and the output error ``y_meas - C x`` (whitened with the estimated noise
covariance) is minimised with :func:`scipy.optimize.least_squares`
(trust-region reflective, bounds, parameters scaled by their initial values).
The sensitivities are analytic: dM, dD, dK, dW by the complex step through the
model's (complex-safe) matrix function, then the forward sensitivity
recursion of the discrete system (:mod:`stagelab.dualstage._lsim`). The
initial state is estimated along with the parameters (``greyest``'s
``InitialState = 'estimate'``). Because the stiction modes are lightly damped
the output-error cost is far from convex; the fit starts from an
equation-error estimate and passes through one-step predictors with fixed
observer gains (shrinking the predictor's memory) before the output error.

**Frequency domain** (:func:`fit_frequency_domain`). The same parameters from
frequency-response data (:class:`FRD`): the full 3x3 FRF or the decoupled
channels of Fig. 8 (through fixed input/output transforms), against the
continuous model ``G(jw) = C (K + jw D - w^2 M)^-1 W`` or, when the data were
sampled (``FRD.dt``), the ZOH-discrete model ``G(z) = C (zI - Ad)^-1 Bd``.
:func:`simulate_closed_loop_frf` produces such data the way Section 5.3
measures it: the platform stabilised by a low-bandwidth controller,
multisine excitation at the plant input, ``G = T_yr T_ur^-1`` (the
input sensitivity ``S_i = T_ur`` divided out).

**Statistics.** Standard errors from the Jacobian at the optimum,
``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual variance; correlation
matrix; NRMSE per output. Parameters that do not (or only in combination)
enter the outputs are detected from the Jacobian -- zero columns and
null directions of its singular value decomposition -- not from their
names; they are held at their initial values and reported.

The machinery works on any parametrised second-order MIMO model
(:class:`GreyBoxModel`); :func:`stiction_model` builds the dual-stage one
from a stage file with the generated code of :mod:`stagelab.dualstage.model._generated`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy import linalg, optimize

from stagelab.config import toml_writer
from stagelab.dualstage.model._generated import PARAM_NAMES
from stagelab.dualstage.params import IDENT_PARAM_NAMES, PARAMETERS
from stagelab.errors import ModelError, StageConfigError
from stagelab.linear.discretize import zoh, zoh_sensitivities
from stagelab.linear.frd import FRD
from stagelab.linear.state_space import position_output, second_order_sensitivities, second_order_state_space

__all__ = [
    "GreyBoxModel",
    "ParameterEstimate",
    "IdentificationResult",
    "FRD",
    "IDENTIFIABLE_CANDIDATES",
    "PARAMETER_UNITS",
    "simulate_outputs",
    "fit_time_domain",
    "fit_frequency_domain",
    "frequency_response",
    "simulate_closed_loop_frf",
    "identifiability",
    "stiction_model",
    "stage_parameters",
    "sensor_noise_std",
    "sensor_noise_cov",
    "simulate_record",
    "identified_stage_toml",
]

#: Physical parameters of the stiction model a user may free ([Pechgraber2025] Table 1).
IDENTIFIABLE_CANDIDATES: tuple[str, ...] = IDENT_PARAM_NAMES

#: SI units of the dual-stage parameters of the model.
PARAMETER_UNITS: dict[str, str] = {n: PARAMETERS[n].unit for n in PARAM_NAMES}

#: Where each parameter lives in a dual-stage stage file.
STAGE_KEYS: dict[str, str] = {n: PARAMETERS[n].key for n in PARAM_NAMES}

#: Parameters that must stay positive (lower bound 0 in the fit).
_POSITIVE = frozenset(PARAMETERS.positive() & set(PARAM_NAMES))

#: Typical magnitudes for scaling parameters whose initial value is zero.
_TYPICAL = {"m": 1e-3, "kg": 1.0, "kg*m**2": 0.1, "N/m": 1e4, "N*m/rad": 100.0, "N*s/m": 1.0, "N*m*s/rad": 1.0}


# ---------------------------------------------------------------------------
# BLAS threads
# ---------------------------------------------------------------------------
class _blas_threads:
    """Limit the OpenBLAS threads of numpy/scipy inside a fit (restored on exit).

    The fits do many small matrix operations (3x3 .. 15x15 exponentials) and
    SVDs of tall, skinny Jacobians; threaded BLAS only adds overhead there and,
    on shared cores, slows them several-fold. Best effort through ctypes on the
    loaded OpenBLAS libraries; a no-op where none is found.
    """

    _PREFIXES = ("openblas_", "scipy_openblas_")
    _SUFFIXES = ("", "64_")

    def __init__(self, n: int = 1) -> None:
        self.n = n
        self.saved: list[tuple[Any, int]] = []

    @staticmethod
    def _handles():
        import ctypes

        try:
            with open("/proc/self/maps", encoding="utf-8") as fh:
                libs = sorted({line.split()[-1] for line in fh if "openblas" in line.lower() and line.split()[-1].startswith("/")})
        except OSError:
            return []
        out = []
        for lib in libs:
            try:
                h = ctypes.CDLL(lib)
            except OSError:
                continue
            for pre in _blas_threads._PREFIXES:
                for suf in _blas_threads._SUFFIXES:
                    get = getattr(h, f"{pre}get_num_threads{suf}", None)
                    put = getattr(h, f"{pre}set_num_threads{suf}", None)
                    if get is not None and put is not None:
                        out.append((get, put))
        return out

    def __enter__(self):
        try:
            for get, put in self._handles():
                self.saved.append((put, int(get())))
                put(self.n)
        except Exception:  # pragma: no cover - best effort only
            pass
        return self

    def __exit__(self, *exc) -> None:
        for put, n in self.saved:
            try:
                put(n)
            except Exception:  # pragma: no cover
                pass
        self.saved = []


def _single_threaded(func):
    """Run ``func`` with single-threaded BLAS (see :class:`_blas_threads`)."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with _blas_threads(1):
            return func(*args, **kwargs)

    return wrapper


# ---------------------------------------------------------------------------
# model
# ---------------------------------------------------------------------------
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
    label : str
        What the model is (for reports), e.g. ``"[Pechgraber2025] Eq. (23), stiction regime"``.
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

    def __post_init__(self) -> None:
        nominal = np.asarray(self.nominal, dtype=float)
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "names", tuple(self.names))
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


def _derivatives(model: GreyBoxModel, p: np.ndarray, idx: Sequence[int]):
    """M, D, K, W at p and their derivatives w.r.t. p[idx] by the complex step (exact to rounding)."""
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
    from stagelab.dualstage._lsim import lsim

    p = values if isinstance(values, np.ndarray) else model.vector(values)
    A, B, Cx = model.state_space(p)
    Ad, Bd = zoh(A, B, dt)
    x0 = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float)
    X = lsim(Ad, Bd, np.ascontiguousarray(u, dtype=float), x0)
    return X @ Cx.T


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterEstimate:
    """One estimated (or held) parameter.

    Attributes
    ----------
    name : str
    value : float
        Estimate [SI] (the initial value if not estimated).
    std : float or None
        Standard error [SI]; None if the parameter was not estimated.
    unit : str
        SI unit.
    initial : float
        Initial value of the fit [SI].
    estimated : bool
        Whether the fit moved it (False: fixed by the user or unidentifiable).
    """

    name: str
    value: float
    std: float | None
    unit: str
    initial: float
    estimated: bool = True

    def __post_init__(self) -> None:
        if not math.isfinite(self.value):
            raise ModelError(f"estimate of {self.name} is not finite ({self.value!r})")

    @property
    def relative_std(self) -> float | None:
        """std / |value| (None if undefined)."""
        if self.std is None or self.value == 0:
            return None
        return self.std / abs(self.value)


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Result of a grey-box fit ([Pechgraber2025] Section 4).

    Attributes
    ----------
    domain : str
        ``"time"`` or ``"freq"``.
    parameters : tuple of ParameterEstimate
        Every candidate the user asked to free (estimated, or held if unidentifiable).
    free : tuple of str
        Names actually estimated.
    covariance : ndarray
        Covariance of the estimated parameters [SI units squared], order of ``free``.
    correlation : ndarray
        Correlation matrix, order of ``free``.
    nrmse : dict
        Normalised RMS output error per output, ``||y - y_sim|| / ||y - mean(y)||``
        (time domain) or per FRF channel (frequency domain).
    unidentifiable : tuple of str
        Parameters held at their initial value because the data cannot determine them.
    reasons : dict
        Why each of ``unidentifiable`` was flagged.
    noise_std : dict
        Residual standard deviation per output [SI] (time domain), the noise estimate.
    x0 : ndarray or None
        Estimated initial state ``[q, q']`` (time domain).
    cost, nfev, success, message, elapsed_s
        Optimiser summary; ``elapsed_s`` is the wall time of the fit [s].
    warnings : tuple of str
    model : GreyBoxModel
    p : ndarray
        Full parameter vector at the optimum [SI].
    t, measured, simulated : ndarray or None
        Time-domain data and the simulated outputs at the optimum (for plots).
    frd : FRD or None
        The frequency-response data of a frequency-domain fit (for plots).
    conditional : dict of str to tuple of str
        Estimated parameters that the data determine only *given* the held
        value of unidentifiable ones (they share a null direction of the
        Jacobian with them): ``{"J_xx": ("y_g",)}``. Their value and standard
        error hold for that held value only.
    combinations : dict of str to dict
        Identifiable combinations (``GreyBoxModel.combinations``) that involve
        a held unidentifiable parameter: ``{"J_xx + m_p*y_g**2": {"value", "std", "unit"}}``
        (std by the delta method from ``covariance``).
    """

    domain: str
    parameters: tuple[ParameterEstimate, ...]
    free: tuple[str, ...]
    covariance: np.ndarray
    correlation: np.ndarray
    nrmse: dict[str, float]
    unidentifiable: tuple[str, ...]
    reasons: dict[str, str]
    noise_std: dict[str, float]
    x0: np.ndarray | None
    cost: float
    nfev: int
    success: bool
    message: str
    elapsed_s: float
    warnings: tuple[str, ...]
    model: GreyBoxModel
    p: np.ndarray
    t: np.ndarray | None = None
    measured: np.ndarray | None = None
    simulated: np.ndarray | None = None
    frd: "FRD | None" = None
    conditional: dict[str, tuple[str, ...]] = field(default_factory=dict)
    combinations: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, name: str) -> ParameterEstimate:
        for est in self.parameters:
            if est.name == name:
                return est
        raise KeyError(f"{name!r} is not among the fitted parameters {[e.name for e in self.parameters]}")

    def value(self, name: str) -> float:
        """Estimate of ``name`` [SI] (any model parameter, fitted or fixed)."""
        return float(self.p[self.model.index(name)])

    def estimates(self) -> dict[str, float]:
        """``{name: value}`` of the reported parameters [SI]."""
        return {e.name: e.value for e in self.parameters}

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: parameters (value, std, unit, initial), nrmse, unidentifiable, fit summary."""
        idx = {n: i for i, n in enumerate(self.free)}
        return {
            "domain": self.domain,
            "model": self.model.label,
            "parameters": {
                e.name: {
                    "value": e.value,
                    "std": e.std,
                    "unit": e.unit,
                    "initial": e.initial,
                    "estimated": e.estimated,
                    "relative_std": e.relative_std,
                    "conditional_on": list(self.conditional.get(e.name, ())),
                }
                for e in self.parameters
            },
            "nrmse": dict(self.nrmse),
            "fit_percent": {k: 100.0 * (1.0 - v) for k, v in self.nrmse.items()},  # MATLAB's FitPercent, 100 (1 - NRMSE)
            "unidentifiable": list(self.unidentifiable),
            "unidentifiable_reasons": dict(self.reasons),
            "identifiable_combinations": {k: dict(v) for k, v in self.combinations.items()},
            "correlation": {"names": list(self.free), "matrix": self.correlation.tolist()},
            "noise_std": dict(self.noise_std),
            "initial_state": None if self.x0 is None else self.x0.tolist(),
            "fit": {
                "cost": self.cost,
                "nfev": self.nfev,
                "success": self.success,
                "message": self.message,
                "elapsed_s": self.elapsed_s,
                "n_free": len(idx),
            },
            "warnings": list(self.warnings),
        }

    def status(self, name: str) -> str:
        """``"estimated"``, ``"estimated given y_g"`` (conditional), ``"unidentifiable, held"`` or ``"fixed"``."""
        e = self[name]
        if e.estimated:
            held = self.conditional.get(name)
            return f"estimated given {', '.join(held)} (held)" if held else "estimated"
        return "unidentifiable, held" if name in self.unidentifiable else "fixed"

    def _header(self) -> str:
        return (f"{self.domain}-domain fit, {self.model.label}: {len(self.free)} parameters, {self.nfev} evaluations, "
                f"{self.elapsed_s:.2f} s, {'converged' if self.success else 'NOT converged'}")

    def __repr__(self) -> str:
        lines = [f"<IdentificationResult {self._header()}>"]
        for e in self.parameters:
            if e.estimated:
                rel = f" ({100 * e.relative_std:.2g} %)" if e.relative_std is not None else ""
                std = f" +- {e.std:.2g}" if e.std is not None else " +- ?"
                cond = f"   given {', '.join(self.conditional[e.name])} (held)" if e.name in self.conditional else ""
                lines.append(f"  {e.name:5s} = {_fmt_value(e.value, e.std)}{std} {e.unit}{rel}   (initial {e.initial:.6g}){cond}")
            else:
                lines.append(f"  {e.name:5s} = {e.value: .6g} {e.unit}   held: {self.reasons.get(e.name, 'fixed')}")
        for k, c in self.combinations.items():
            lines.append(f"  {k} = {_fmt_value(c['value'], c['std'])} +- {c['std']:.2g} {c['unit']}   (identifiable combination)")
        lines.append("  nrmse: " + ", ".join(f"{k} {v:.3g}" for k, v in self.nrmse.items()))
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)

    __str__ = __repr__

    def _repr_html_(self) -> str:
        """Jupyter: the estimates as an HTML table, then combinations, NRMSE and warnings."""
        from html import escape

        def row(cells, tag="td"):
            return "<tr>" + "".join(f"<{tag}>{escape(str(c))}</{tag}>" for c in cells) + "</tr>"

        out = [f"<p><b>IdentificationResult</b>: {escape(self._header())}</p>", "<table>",
               row(["name", "value", "std", "unit", "initial", "status"], "th")]
        for e in self.parameters:
            out.append(row([e.name, _fmt_value(e.value, e.std), "" if e.std is None else f"{e.std:.3g}", e.unit,
                            f"{e.initial:.6g}", self.status(e.name)]))
        for k, c in self.combinations.items():
            out.append(row([k, _fmt_value(c["value"], c["std"]), f"{c['std']:.3g}", c["unit"], "", "identifiable combination"]))
        out.append("</table>")
        out.append("<p>NRMSE: " + escape(", ".join(f"{k} {v:.3g}" for k, v in self.nrmse.items())) + "</p>")
        for n in self.unidentifiable:
            out.append(f"<p>unidentifiable: {escape(n)}: {escape(self.reasons.get(n, ''))}</p>")
        for w in self.warnings:
            out.append(f"<p>warning: {escape(w)}</p>")
        return "\n".join(out)


def _fmt_value(value: float, std: float | None) -> str:
    """``value`` with digits down to the second significant digit of ``std`` (6 significant without std)."""
    if std is None or not math.isfinite(std) or std <= 0 or value == 0:
        return f"{value:.6g}"
    digits = int(math.floor(math.log10(abs(value)))) - int(math.floor(math.log10(std))) + 2
    return f"{value:.{max(2, min(digits, 15))}g}"


# ---------------------------------------------------------------------------
# identifiability
# ---------------------------------------------------------------------------
def identifiability(
    J: np.ndarray, names: Sequence[str], rcond: float = 1e-7, partners: dict[str, tuple[str, ...]] | None = None
) -> tuple[list[str], dict[str, str]]:
    """Find parameters the data cannot determine, from the Jacobian alone.

    Parameters
    ----------
    J : ndarray, shape (n_res, P)
        Weighted residual Jacobian with respect to *relative* parameter changes
        (columns scaled by the parameter magnitudes).
    names : sequence of str
        Column names.
    rcond : float
        Singular values below ``rcond`` times the largest (of the column-normalised
        Jacobian) are null directions.
    partners : dict, optional
        Filled with, for each parameter flagged for a null direction, the other
        parameters that move along it (they are determined only given its value).

    Returns
    -------
    flagged : list of str
        Unidentifiable parameters: zero columns (the parameter does not enter the
        outputs at all), then, for each null direction, the parameter whose relative
        change along it is largest (the one least determined).
    reasons : dict of str to str
    """
    names = list(names)
    norms = np.linalg.norm(J, axis=0)
    top = float(norms.max()) if norms.size else 0.0
    flagged: list[str] = []
    reasons: dict[str, str] = {}
    keep = []
    for j, n in enumerate(names):
        if top == 0 or norms[j] <= 1e-12 * top:
            flagged.append(n)
            reasons[n] = "does not enter the model outputs (zero Jacobian column)"
        else:
            keep.append(j)
    while len(keep) > 1:
        Jn = J[:, keep] / norms[keep]
        _, s, vt = np.linalg.svd(Jn, full_matrices=False)
        if s[-1] >= rcond * s[0]:
            break
        v = vt[-1] / norms[keep]  # null direction in relative coordinates
        k = int(np.argmax(np.abs(v)))
        name = names[keep[k]]
        v = v / v[k]  # relative change of each parameter per relative change of `name`
        moved = [i for i in np.argsort(-np.abs(v)) if i != k and abs(v[i]) > 1e-4]
        why = f"null direction of the output sensitivity (singular value {s[-1] / s[0]:.1e} of the largest)"
        if moved:
            # a +1 % change of `name` is compensated by v[i] * 1 % of parameter i
            why += f": a +1 % change is compensated by {', '.join(f'{names[keep[i]]} ({v[i]:+.3g} %)' for i in moved[:4])}"
        if partners is not None:
            partners[name] = tuple(names[keep[i]] for i in moved)
        flagged.append(name)
        reasons[name] = why
        keep.pop(k)
    return flagged, reasons


def _covariance(J: np.ndarray, dof: int, ssr: float) -> tuple[np.ndarray, float]:
    """``s^2 (J^T J)^-1`` via the SVD, with ``s^2 = ssr / dof``."""
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    tol = s[0] * max(J.shape) * np.finfo(float).eps if s.size else 0.0
    inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0) ** 2, np.inf)
    s2 = ssr / max(dof, 1)
    cov = (vt.T * inv) @ vt if np.all(np.isfinite(inv)) else np.full((J.shape[1], J.shape[1]), np.inf)
    return cov * s2, s2


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = cov / np.outer(d, d)
    return np.clip(np.nan_to_num(out), -1.0, 1.0)


def _relative_columns(J: np.ndarray, values: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Jacobian columns per relative change of the *current* values (the fit's z are relative to the initial ones)."""
    f = np.where(values != 0, np.abs(values) / scales, 1.0)
    return J * f


def _update_reasons(reasons: dict[str, str], partners: dict[str, tuple[str, ...]], J: np.ndarray,
                    names: Sequence[str], flagged: Sequence[str], rcond: float) -> None:
    """Replace the reasons of ``flagged`` by those at the estimate (same flags; the percentages move with it)."""
    new_partners: dict[str, tuple[str, ...]] = {}
    again, why = identifiability(J, names, rcond, new_partners)
    for nm in flagged:
        if nm in again and nm in why:
            reasons[nm] = why[nm] + " (at the estimate)"
            if nm in new_partners:
                partners[nm] = new_partners[nm]


def _conditional(flagged: Sequence[str], partners: Mapping[str, tuple[str, ...]], free_names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """``{estimated parameter: held parameters it shares a null direction with}``."""
    out: dict[str, list[str]] = {}
    for held in flagged:
        for q in partners.get(held, ()):
            if q in free_names and held not in free_names:
                out.setdefault(q, []).append(held)
    return {k: tuple(v) for k, v in out.items()}


def _combinations(model: GreyBoxModel, p: np.ndarray, free_names: Sequence[str], cov: np.ndarray,
                  held: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Value and delta-method std of the model's combinations that involve a held parameter."""
    out = {}
    if not model.combinations or not held:
        return out
    free_idx = [model.index(n) for n in free_names]
    held_idx = [model.index(n) for n in held]

    def grad(f, idx):
        g = np.empty(len(idx))
        for j, i in enumerate(idx):
            h = 1e-30 * max(abs(p[i]), 1e-12)
            pc = p.astype(complex)
            pc[i] += 1j * h
            g[j] = float(np.imag(f(pc))) / h
        return g

    for name, (f, unit) in model.combinations.items():
        gh = grad(f, held_idx)
        if not np.any(gh != 0):
            continue  # does not involve a held parameter
        g = grad(f, free_idx)
        var = float(g @ cov @ g) if np.all(np.isfinite(cov)) else math.inf
        involves = [n for n, gi in zip(free_names, g) if gi != 0] + [n for n, gi in zip(held, gh) if gi != 0]
        out[name] = {"value": float(np.real(f(p.astype(float)))), "std": math.sqrt(max(var, 0.0)), "unit": unit,
                     "involves": involves}
    return out


def _none_identifiable(requested: Sequence[str], reasons: Mapping[str, str]) -> ModelError:
    why = "; ".join(f"{n} {reasons.get(n, '')}" for n in requested)
    if all("zero Jacobian column" in reasons.get(n, "") for n in requested) and len(requested) > 1:
        why = ("no free parameter changes the simulated outputs (zero Jacobian columns): "
               "do the inputs excite the platform, are they all zero?")
    return ModelError(f"nothing to estimate: none of {', '.join(requested)} can be determined from these data: {why}")


# ---------------------------------------------------------------------------
# shared fit machinery
# ---------------------------------------------------------------------------
def _scales(model: GreyBoxModel, p0: np.ndarray, idx: Sequence[int]) -> np.ndarray:
    out = []
    for j in idx:
        v = abs(p0[j])
        out.append(v if v > 0 else _TYPICAL.get(model.unit(model.names[j]), 1.0))
    return np.array(out, dtype=float)


def _resolve_free(model: GreyBoxModel, free: Iterable[str] | None) -> list[str]:
    if free is None:
        free = [n for n in IDENTIFIABLE_CANDIDATES if n in model.names]
    free = [f.strip() for f in free if f.strip()]
    for n in free:
        if n not in model.names:
            cand = [c for c in IDENTIFIABLE_CANDIDATES if c in model.names]
            other = [c for c in model.names if c not in cand]
            hint = (f"free any of {', '.join(cand)} (the parameters [Pechgraber2025] Sec. 4 identifies)"
                    + (f" or {', '.join(other)}" if other else "")) if cand else f"the model has {', '.join(model.names)}"
            raise StageConfigError(f"unknown parameter {n!r}; {hint}", "free")
    if len(set(free)) != len(free):
        raise StageConfigError(f"free parameters repeat: {free}", "free")
    if not free:
        raise StageConfigError("no parameter to estimate; give at least one free parameter", "free")
    return free


def _bounds(model: GreyBoxModel, names: Sequence[str], scales: np.ndarray, bounds: Mapping[str, tuple[float, float]] | None):
    lo, hi = [], []
    for n, s in zip(names, scales):
        if bounds and n in bounds:
            a, b = bounds[n]
        elif n in model.positive:
            a, b = 0.0, math.inf
        else:
            a, b = -math.inf, math.inf
        lo.append(a / s)
        hi.append(b / s)
    return np.array(lo), np.array(hi)


class _Cache:
    """Evaluate residual and Jacobian together (one simulation per point)."""

    def __init__(self, fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]):
        self.fn = fn
        self.z: np.ndarray | None = None
        self.r = self.J = None
        self.count = 0

    def _eval(self, z: np.ndarray) -> None:
        if self.z is None or not np.array_equal(z, self.z):
            with np.errstate(over="ignore", invalid="ignore"):
                r, J = self.fn(z)
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                # an unstable trial model overflowed: a huge, finite residual makes
                # the trust region reject the step (the Jacobian is not used then)
                r = np.full(r.shape, 1e30)
                J = np.zeros(J.shape)
            self.r, self.J = r, J
            self.z = np.array(z)
            self.count += 1

    def res(self, z):
        self._eval(z)
        return self.r

    def jac(self, z):
        self._eval(z)
        return self.J


def _least_squares(cache: _Cache, z0, lo, hi, max_nfev: int):
    z0 = np.clip(z0, np.where(np.isfinite(lo), lo + 1e-12, lo), np.where(np.isfinite(hi), hi - 1e-12, hi))
    return optimize.least_squares(
        cache.res, z0, jac=cache.jac, bounds=(lo, hi), method="trf", x_scale=1.0,
        ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=max_nfev,
    )


def _initial_vector(model: GreyBoxModel, initial: Mapping[str, float] | np.ndarray | None) -> np.ndarray:
    if initial is None:
        return model.nominal.copy()
    if isinstance(initial, np.ndarray):
        if initial.shape != model.nominal.shape:
            raise StageConfigError(f"initial vector has shape {initial.shape}, expected {model.nominal.shape}", "initial")
        return initial.astype(float).copy()
    return model.vector(initial)


# ---------------------------------------------------------------------------
# time domain
# ---------------------------------------------------------------------------
def _equation_error_start(model: GreyBoxModel, u, y, dt, p0, names, scales, bounds, max_nfev, valid=None):
    """Starting values from the equation error ``M q'' + D q' + K q - W u`` (central differences).

    Output-error fits of lightly damped modes are far from convex (a 15 %
    frequency error drifts the phase by cycles over a step); the equation
    error is a smooth function of the parameters and lands close to the
    optimum, from where the output-error fit converges in a few iterations.
    Needs an invertible output matrix and finite data (gaps bridged); rows
    where ``valid`` (N,) is False -- gaps and the filter's reach around them --
    are left out. Returns None when not applicable.
    """
    C = model.output_matrix
    if C.shape[0] != C.shape[1] or np.linalg.cond(C) > 1e8 or not np.all(np.isfinite(y)) or y.shape[0] < 10:
        return None
    from scipy.signal import butter, sosfiltfilt

    # The same zero-phase low-pass on inputs and outputs keeps the (linear)
    # equation of motion valid and removes the sensor noise that the second
    # difference would amplify (~ f^2).
    sos = butter(4, 0.16, output="sos")  # 0.08 / dt [Hz], i.e. 80 Hz at 1 kHz
    q = sosfiltfilt(sos, y @ np.linalg.inv(C).T, axis=0)
    uf = sosfiltfilt(sos, u, axis=0)
    qd = (q[2:] - q[:-2]) / (2 * dt)
    qdd = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2
    edge = min(100, y.shape[0] // 10)
    keep = np.zeros(y.shape[0] - 2, dtype=bool)
    keep[edge:-edge] = True
    if valid is not None:
        reach = 60  # samples of the filter's impulse response (and the stencil)
        bad = np.convolve(~np.asarray(valid, dtype=bool), np.ones(2 * reach + 1), mode="same") > 0
        keep &= ~bad[1:-1]
    q, qd, qdd, uk = q[1:-1][keep], qd[keep], qdd[keep], uf[1:-1][keep]
    if q.shape[0] < 10 * len(names):
        return None
    idx = [model.index(nm) for nm in names]
    M, D, K, W = (np.asarray(a, dtype=float) for a in model.matrices(p0))
    rows = qdd @ M.T + qd @ D.T + q @ K.T
    wrow = 1.0 / np.maximum(np.sqrt(np.mean(rows**2, axis=0)), 1e-300)

    def fn(z):
        p = p0.copy()
        p[idx] = z * scales
        (M, D, K, W), (dM, dD, dK, dW) = _derivatives(model, p, idx)
        r = ((qdd @ M.T + qd @ D.T + q @ K.T - uk @ W.T) * wrow).ravel()
        J = np.empty((r.size, len(idx)))
        for j in range(len(idx)):
            J[:, j] = ((qdd @ dM[j].T + qd @ dD[j].T + q @ dK[j].T - uk @ dW[j].T) * wrow).ravel() * scales[j]
        return r, J

    lo, hi = _bounds(model, names, scales, bounds)
    try:
        res = _least_squares(_Cache(fn), p0[idx] / scales, lo, hi, max_nfev)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return res.x if np.all(np.isfinite(res.x)) else None


@_single_threaded
def fit_time_domain(
    model: GreyBoxModel,
    record,
    free: Iterable[str] | None = None,
    initial: Mapping[str, float] | np.ndarray | None = None,
    *,
    initial_state: str = "estimate",
    bounds: Mapping[str, tuple[float, float]] | None = None,
    noise: Sequence[float] | np.ndarray | None = None,
    fix_unidentifiable: bool = True,
    rcond: float = 1e-7,
    max_nfev: int = 60,
    start: str = "equation-error",
    horizons: Sequence[float] = (0.02, 0.1, 0.5),
    every: int | None = None,
) -> IdentificationResult:
    """Output-error grey-box fit to sampled input/output data ([Pechgraber2025] Section 4, Fig. 6).

    Parameters
    ----------
    model : GreyBoxModel
        E.g. :func:`stiction_model` of a stage.
    record : IORecord
        Uniformly sampled data with outputs (:mod:`stagelab.dualstage.iodata`);
        NaN output samples are skipped (the simulation runs through them).
    free : iterable of str, optional
        Parameters to estimate (default: :data:`IDENTIFIABLE_CANDIDATES` in the model).
    initial : mapping or ndarray, optional
        Initial values by name over the nominal ones (or a full vector) [SI].
    initial_state : {"estimate", "zero"}
        Estimate ``x0 = [q(0), q'(0)]`` with the parameters, or start at rest.
    bounds : mapping of name to (low, high), optional
        [SI]; default ``(0, inf)`` for masses, inertias and stiffnesses, free otherwise.
    noise : sequence of float or ndarray (n_out, n_out), optional
        Output noise standard deviations [SI] or their covariance matrix, for
        the weighting. Default: estimated; a second pass prewhitens the outputs
        with the residual covariance of the first (maximum likelihood for
        Gaussian noise of unknown covariance, the determinant criterion of
        ``greyest``) -- the noise of y1, y2 and theta is correlated when they
        are computed from interferometer beams.
    fix_unidentifiable : bool
        Hold parameters flagged by :func:`identifiability` at their initial
        values (default). Otherwise they stay free and the warnings say so.
    rcond : float
        Relative singular-value threshold of the identifiability check.
    max_nfev : int
        Maximum model evaluations per pass.
    start : {"equation-error", "initial"}
        Start the output-error fit from the equation-error estimate
        (``M q'' + D q' + K q = W u`` with central differences of the outputs,
        itself started from ``initial``), or directly from ``initial``.
    horizons : sequence of float
        Predictor horizons [s] of the continuation before the output-error fit:
        one-step predictors with a fixed observer gain placing the error
        dynamics at the model poles shifted left by ``1/tau`` (a prediction-error
        fit, as ``greyest`` with a disturbance model). Empty: output error only.
    every : int, optional
        Fit the outputs at every ``every``-th sample (the model is still simulated
        at every sample, inputs held). Default: 1 up to 50,000 samples, then the
        smallest step that keeps at most 50,000 (a 25 s rig record at 10 kHz uses
        every 5th sample; the standard errors are those of the samples used).

    Returns
    -------
    IdentificationResult
    """
    from stagelab.dualstage._lsim import lsim_sens

    if initial_state not in ("estimate", "zero"):
        raise StageConfigError(f"initial_state must be 'estimate' or 'zero', got {initial_state!r}", "initial_state")
    if not getattr(record, "has_outputs", False):
        raise StageConfigError("the record has no outputs to fit (it is an input file)", "outputs")
    record.require_uniform()
    t0 = time.perf_counter()
    dt = record.dt
    u = np.ascontiguousarray(record.inputs, dtype=float)
    y = np.asarray(record.outputs, dtype=float)
    mask = np.isfinite(y)
    if u.shape[1] != model.n_in or y.shape[1] != model.n_out:
        raise StageConfigError(f"record has {u.shape[1]} inputs / {y.shape[1]} outputs, the model {model.n_in} / {model.n_out}")
    ym = np.where(mask, y, 0.0)
    requested = _resolve_free(model, free)
    p0 = _initial_vector(model, initial)
    C = model.output_matrix
    Cx = model._cx()
    c_is_eye = C.shape[0] == C.shape[1] and np.array_equal(C, np.eye(C.shape[0]))
    full = bool(mask.all())
    n = 2 * model.n_q
    Cpinv = np.linalg.pinv(model.output_matrix)
    q_rms = np.sqrt(np.mean((ym @ Cpinv.T) ** 2, axis=0)) + 1e-30
    x_scale = np.concatenate([q_rms, q_rms * 2 * math.pi * 10.0])
    n_x0 = n if initial_state == "estimate" else 0

    # output weighting: r_k = L (y_k - y_sim_k), L = chol(Sigma)^-1 (prewhitening)
    spread = np.array([np.std(y[mask[:, i], i]) for i in range(model.n_out)])
    spread = np.where(spread > 0, spread, 1.0)
    if noise is not None:
        Wt = _whitening(noise, model.n_out)
    else:
        Wt = np.diag(1.0 / spread)

    # NaN gaps bridged linearly -- only for the starting stages (equation error,
    # observer input); the output-error fit skips the missing samples.
    y_filled = np.ascontiguousarray(_bridge_gaps(y, mask))
    x_rest = np.concatenate([ym[0] @ Cpinv.T, np.zeros(model.n_q)])
    # long records (a rig at 10 kHz): simulate every sample, fit every k-th
    every = int(every) if every else max(1, int(math.ceil(y.shape[0] / 50_000)))
    if every < 1:
        raise StageConfigError(f"every must be a positive integer, got {every}", "every")
    ym_fit = np.ascontiguousarray(ym[::every])

    def build(names: list[str], Wt: np.ndarray, L: np.ndarray | None = None, use: np.ndarray | None = None):
        """Residual/Jacobian; with an observer gain L the one-step predictor
        x[k+1] = (Ad - L Cx) x[k] + Bd u[k] + L y[k] (L fixed) replaces the simulation.
        ``use`` (N, n_out) overrides which samples enter the residual."""
        use_mask = (mask if use is None else use)[::every]
        use_full = bool(use_mask.all())
        diag = np.diag(Wt)
        if not use_full:
            Wt = np.diag(diag)  # NaN gaps: per-output weights only
        idx = [model.index(nm) for nm in names]
        scales = _scales(model, p0, idx)
        P = len(idx)
        n_x = n_x0 if L is None else 0
        uu = u if L is None else np.ascontiguousarray(np.hstack([u, y_filled]))

        def fn(z: np.ndarray):
            p = p0.copy()
            p[idx] = z[:P] * scales
            x0 = z[P:] * x_scale if n_x else (np.zeros(n) if L is None else x_rest)
            mats, dmats = _derivatives(model, p, idx)
            A, B, dA, dB = second_order_sensitivities(mats, dmats)
            Ad, Bd, dAd, dBd = zoh_sensitivities(A, B, dA, dB, dt)
            if L is not None:
                Ad = Ad - L @ Cx
                Bd = np.hstack([Bd, L])
                dBd = np.concatenate([dBd, np.zeros((P, n, L.shape[1]))], axis=2)
            if n_x:
                dAd = np.concatenate([dAd, np.zeros((n, n, n))])
                dBd = np.concatenate([dBd, np.zeros((n, n, Bd.shape[1]))])
                dx0 = np.zeros((P + n, n))
                dx0[P:] = np.diag(x_scale)
            else:
                dx0 = np.zeros((P, n))
            X, S = lsim_sens(Ad, Bd, dAd, dBd, uu, x0, dx0, every)
            nq = model.n_q
            Y = X[:, :nq] @ C.T if not c_is_eye else X[:, :nq]
            dY = S[:, :, :nq] @ C.T if not c_is_eye else S[:, :, :nq]
            if use_full:
                r = ((Y - ym_fit) @ Wt.T).ravel()
                J = (dY @ Wt.T).reshape(dY.shape[0], -1).T
            else:
                r = ((Y - ym_fit) * diag)[use_mask]
                J = (dY * diag)[:, use_mask].T
            J = np.ascontiguousarray(J)
            if P:
                J[:, :P] *= scales
            return r, J

        return idx, scales, fn

    warnings: list[str] = []
    carts = getattr(record, "carts", None)
    if carts is not None and np.any(np.isfinite(carts)):
        moved = float(np.nanmax(np.abs(carts - carts[0])))
        y_span = float(np.nanmax(np.abs(y[:, :2]))) if y.shape[1] >= 2 else float(np.nanmax(np.abs(y)))
        if y_span > 0 and moved > 0.01 * y_span:
            warnings.append(
                f"the recorded carts moved by up to {moved:.3g} m ({100 * moved / y_span:.2g} % of the platform motion): "
                "the stiction-regime model ([Pechgraber2025] Sec. 3.3) assumes they stand still"
            )
    # identifiability at the initial point
    idx, scales, fn = build(requested, Wt)
    z_init = np.concatenate([p0[idx] / scales, np.zeros(n_x0)])
    _, J0 = fn(z_init)
    partners: dict[str, tuple[str, ...]] = {}
    flagged, reasons = identifiability(J0[:, : len(idx)], requested, rcond, partners)
    free_names = [nm for nm in requested if not (fix_unidentifiable and nm in flagged)]
    if flagged and not fix_unidentifiable:
        warnings.append(f"unidentifiable parameters left free: {', '.join(flagged)}")
    if not free_names:
        raise _none_identifiable(requested, reasons)

    total_nfev = 0
    z_x0 = np.zeros(n_x0)
    z_p = None
    start_from = "initial values"
    if start == "equation-error":
        idx, scales, _ = build(free_names, Wt)
        z_p = _equation_error_start(model, u, y_filled, dt, p0, free_names, scales, bounds, max_nfev, mask.all(axis=1))
        if z_p is not None and not _plausible(z_p, p0[idx]):
            warnings.append(f"equation-error start rejected: it moved parameters beyond a factor {_START_FACTOR:g} "
                            "of their initial values (the data may not follow the model)")
            z_p = None
        if z_p is not None:
            start_from = "equation-error estimate"
    elif start != "initial":
        raise StageConfigError(f"start must be 'equation-error' or 'initial', got {start!r}", "start")
    # Continuation over the predictor horizon: one-step predictors with a fixed
    # observer gain whose error dynamics decay in tau (the modes shifted left by
    # 1/tau), then the plain simulation (output error). Lightly damped modes make
    # the output-error cost very non-convex (a 1 % frequency error drifts the
    # phase of a 36 Hz, tau = 1 s mode by radians); short predictors see only
    # a few periods at a time, where the cost is nearly quadratic.
    if z_p is None:
        idx, scales, _ = build(free_names, Wt)
        z_p = p0[idx] / scales
    if horizons:
        for tau in horizons:
            idx, scales, _ = build(free_names, Wt)
            L = _observer_gain(model, _with(p0, idx, z_p * scales), dt, float(tau))
            if L is None:
                break
            use = None
            if not full:  # the observer is fed bridged samples in a gap: skip the gap and 3 tau after it
                n_after = int(math.ceil(3 * tau / dt))
                gap = ~mask.all(axis=1)
                spread_gap = np.convolve(gap.astype(float), np.ones(n_after + 1), mode="full")[: gap.size] > 0
                use = mask & ~spread_gap[:, None]
            _, _, fn_obs = build(free_names, Wt, L, use)
            lo, hi = _bounds(model, free_names, scales, bounds)
            cache = _Cache(fn_obs)
            r_obs = _least_squares(cache, z_p, lo, hi, max_nfev)
            total_nfev += cache.count
            if not _plausible(r_obs.x, p0[idx]):
                warnings.append(f"predictor stage tau = {tau:g} s rejected: it moved parameters beyond a factor "
                                f"{_START_FACTOR:g} of their initial values")
                break
            z_p = r_obs.x
    res = None
    passes = 1 if noise is not None else 2
    for k in range(passes):
        idx, scales, fn = build(free_names, Wt)
        z_p = p0[idx] / scales if z_p is None else z_p
        cache = _Cache(fn)
        lo, hi = _bounds(model, free_names, scales, bounds)
        lo = np.concatenate([lo, np.full(n_x0, -np.inf)])
        hi = np.concatenate([hi, np.full(n_x0, np.inf)])
        res = _least_squares(cache, np.concatenate([z_p, z_x0]), lo, hi, max_nfev)
        total_nfev += cache.count
        z_p, z_x0 = res.x[: len(idx)], res.x[len(idx) :]
        if k + 1 < passes:
            # maximum-likelihood reweighting: the residual covariance (floored for noise-free data)
            E = simulate_outputs(model, u, dt, _with(p0, idx, z_p * scales), z_x0 * x_scale if n_x0 else None) - y
            if full:
                Sigma = E.T @ E / E.shape[0]
            else:
                Sigma = np.diag([np.nanmean(E[:, i] ** 2) for i in range(model.n_out)])
            Sigma = Sigma + np.diag((1e-9 * spread) ** 2)
            Wt = _whitening(Sigma, model.n_out)

    assert res is not None
    p = p0.copy()
    p[idx] = z_p * scales
    x0 = z_x0 * x_scale if n_x0 else None
    # statistics at the optimum
    r, J = fn(res.x)
    ssr = float(r @ r)
    dof = r.size - J.shape[1]
    cov_z, _ = _covariance(J, dof, ssr)
    P = len(idx)
    cov = cov_z[:P, :P] * np.outer(scales, scales)
    flagged_after, reasons_after = identifiability(J[:, :P], free_names, rcond)
    for nm in flagged_after:
        warnings.append(f"{nm} is not identifiable at the optimum: {reasons_after[nm]}")
    if any(nm in reasons and nm not in free_names for nm in flagged):
        # the reasons of the held parameters, re-evaluated at the estimate (the compensating changes depend on it)
        idx_r, scales_r, fn_r = build(requested, Wt)
        _, J_r = fn_r(np.concatenate([p[idx_r] / scales_r, res.x[P:]]))
        _update_reasons(reasons, partners, _relative_columns(J_r[:, : len(idx_r)], p[idx_r], scales_r), requested, flagged, rcond)
    if not res.success:
        warnings.append(f"optimiser did not converge: {res.message}")
    sim = simulate_outputs(model, u, dt, p, x0)
    nrmse = {}
    noise_out = {}
    for i, name in enumerate(model.output_names):
        yi = y[mask[:, i], i]
        ei = yi - sim[mask[:, i], i]
        denom = np.linalg.norm(yi - yi.mean())
        nrmse[name] = float(np.linalg.norm(ei) / denom) if denom > 0 else math.nan
        noise_out[name] = float(np.sqrt(np.mean(ei**2)))
    std = np.sqrt(np.abs(np.diag(cov)))
    ests = _estimates(model, requested, free_names, p, p0, std, warnings)
    conditional, combos = _conditional_report(model, p, flagged, partners, free_names, cov, warnings)
    return IdentificationResult(
        domain="time",
        parameters=ests,
        free=tuple(free_names),
        covariance=cov,
        correlation=_correlation(cov),
        nrmse=nrmse,
        unidentifiable=tuple(nm for nm in flagged if nm in requested) if fix_unidentifiable else tuple(flagged),
        reasons=reasons,
        noise_std=noise_out,
        x0=x0,
        cost=float(res.cost),
        nfev=total_nfev,
        success=bool(res.success),
        message=f"{res.message} (output error started from the {start_from}"
                + (f"; outputs fitted at every {every}th sample)" if every > 1 else ")"),
        elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings),
        model=model,
        p=p,
        t=record.t,
        measured=y,
        simulated=sim,
        conditional=conditional,
        combinations=combos,
    )


_START_FACTOR = 2.0


def _plausible(z: np.ndarray, p_init: np.ndarray) -> bool:
    """Whether a starting-stage estimate stays within a factor of the initial values (z = p / |p_init|)."""
    if not np.all(np.isfinite(z)):
        return False
    ratio = np.abs(z[p_init != 0])
    sign_ok = np.all(np.sign(z[p_init != 0]) == np.sign(p_init[p_init != 0]))
    return bool(sign_ok and np.all(ratio <= _START_FACTOR) and np.all(ratio >= 1.0 / _START_FACTOR))


def _bridge_gaps(y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``y`` with NaN runs replaced by linear interpolation (held at the ends)."""
    out = np.array(y, dtype=float)
    k = np.arange(y.shape[0])
    for i in range(y.shape[1]):
        ok = mask[:, i]
        if not ok.all() and ok.any():
            out[~ok, i] = np.interp(k[~ok], k[ok], y[ok, i])
    return out


def _observer_gain(model: GreyBoxModel, p: np.ndarray, dt: float, tau: float) -> np.ndarray | None:
    """Observer gain L placing eig(Ad - L Cx) at exp((lambda_i - 1/tau) dt) (None if placement fails)."""
    from scipy.signal import place_poles

    A, B, Cx = model.state_space(p)
    Ad, _ = zoh(A, B, dt)
    lam = np.linalg.eigvals(A) - 1.0 / tau
    poles = np.exp(lam * dt)
    poles = np.where(np.abs(poles.imag) < 1e-12, poles.real, poles)
    try:
        return place_poles(Ad.T, Cx.T, poles).gain_matrix.T
    except (ValueError, np.linalg.LinAlgError):
        return None


def _with(p0: np.ndarray, idx: Sequence[int], values: np.ndarray) -> np.ndarray:
    p = p0.copy()
    p[list(idx)] = values
    return p


def _whitening(noise, n: int) -> np.ndarray:
    """``L^-1`` with ``L L^T = Sigma`` from standard deviations (n,) or a covariance (n, n)."""
    a = np.asarray(noise, dtype=float)
    if a.shape == (n,):
        if np.any(~np.isfinite(a)) or np.any(a <= 0):
            raise StageConfigError(f"noise standard deviations must be positive, got {a}", "noise")
        return np.diag(1.0 / a)
    if a.shape == (n, n):
        try:
            L = np.linalg.cholesky(0.5 * (a + a.T))
        except np.linalg.LinAlgError:
            raise StageConfigError("the noise covariance is not positive definite", "noise") from None
        return linalg.solve_triangular(L, np.eye(n), lower=True)
    raise StageConfigError(f"noise must have shape ({n},) or ({n}, {n}), got {a.shape}", "noise")


def _estimates(model, requested, free_names, p, p0, std, warnings) -> tuple[ParameterEstimate, ...]:
    out = []
    pos = {nm: i for i, nm in enumerate(free_names)}
    for nm in requested:
        j = model.index(nm)
        if nm in pos:
            s = float(std[pos[nm]])
            out.append(ParameterEstimate(nm, float(p[j]), s if math.isfinite(s) else None, model.unit(nm), float(p0[j]), True))
            if math.isfinite(s) and p[j] != 0 and s > abs(p[j]):
                warnings.append(f"{nm} is poorly determined: standard error {s:.3g} exceeds |value| {abs(p[j]):.3g}")
        else:
            out.append(ParameterEstimate(nm, float(p0[j]), None, model.unit(nm), float(p0[j]), False))
    return tuple(out)


def _sign_invariant(model: GreyBoxModel, p: np.ndarray, j: int) -> bool:
    """Whether M, D, K, W (and so every output) are unchanged by p_j -> -p_j."""
    q = p.copy()
    q[j] = -q[j]
    for a, b in zip(model.matrices(p), model.matrices(q)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if not np.allclose(a, b, rtol=1e-12, atol=1e-14 * max(np.abs(a).max(), 1e-300)):
            return False
    return True


def _conditional_report(model, p, flagged, partners, free_names, cov, warnings):
    """Conditional estimates and identifiable combinations, with a warning that says what they mean."""
    held = [n for n in flagged if n not in free_names]
    for n in free_names:  # a parameter that enters only squared (y_g: m_p y_g^2): its sign is not in the data
        j = model.index(n)
        if p[j] != 0 and _sign_invariant(model, p, j):
            warnings.append(f"the sign of {n} is not determined by the data: the model is unchanged by {n} -> -{n} "
                            f"(the estimate {p[j]:.6g} {model.unit(n)} takes the sign of the initial value)")
    conditional = _conditional(held, partners, free_names)
    combos = _combinations(model, p, free_names, cov, held)
    by_held: dict[str, list[str]] = {}
    for q, hs in conditional.items():
        for h in hs:
            by_held.setdefault(h, []).append(q)
    for h, qs in by_held.items():
        j = model.index(h)
        msg = (f"{', '.join(qs)} {'is' if len(qs) == 1 else 'are'} determined only given the held "
               f"{h} = {p[j]:.6g} {model.unit(h)} (not identifiable on {'its' if len(qs) == 1 else 'their'} own)")
        mine = [k for k, c in combos.items() if h in c["involves"]]
        if mine:
            msg += "; the data fix " + ", ".join(f"{k} = {_fmt_value(combos[k]['value'], combos[k]['std'])} +- "
                                                 f"{combos[k]['std']:.2g} {combos[k]['unit']}" for k in mine)
        warnings.append(msg)
    return conditional, combos


# ---------------------------------------------------------------------------
# frequency domain
# ---------------------------------------------------------------------------
def frequency_response(
    model: GreyBoxModel, freqs_hz: np.ndarray, values: Mapping[str, float] | np.ndarray | None = None, dt: float | None = None
) -> np.ndarray:
    """Model FRF ``C (K + jw D - w^2 M)^-1 W`` (or the ZOH-discrete one if ``dt``), shape (F, n_out, n_in)."""
    p = values if isinstance(values, np.ndarray) else model.vector(values)
    G, _ = _frf_sens(model, p, [], np.asarray(freqs_hz, dtype=float), dt)
    return G


def _frf_sens(model: GreyBoxModel, p, idx, f, dt):
    w = 2 * math.pi * f
    mats, dmats = _derivatives(model, p, idx)
    if dt is None:
        M, D, K, W = mats
        H = K[None] + 1j * w[:, None, None] * D[None] - (w**2)[:, None, None] * M[None]
        X = np.linalg.solve(H, np.broadcast_to(W, (f.size,) + W.shape))  # H^-1 W
        C = model.output_matrix
        G = C @ X
        dG = []
        for dM, dD, dK, dW in zip(*dmats):
            dH = dK[None] + 1j * w[:, None, None] * dD[None] - (w**2)[:, None, None] * dM[None]
            dG.append(C @ np.linalg.solve(H, dW[None] - dH @ X))
        return G, dG
    A, B, dA, dB = second_order_sensitivities(mats, dmats)
    Ad, Bd, dAd, dBd = zoh_sensitivities(A, B, dA, dB, dt)
    z = np.exp(1j * w * dt)
    n = Ad.shape[0]
    R = z[:, None, None] * np.eye(n)[None] - Ad[None]
    X = np.linalg.solve(R, np.broadcast_to(Bd, (f.size,) + Bd.shape))
    Cx = model._cx()
    G = Cx @ X
    dG = [Cx @ np.linalg.solve(R, dAd[j][None] @ X + dBd[j][None]) for j in range(len(idx))]
    return G, dG


def _frf_equation_error_start(model: GreyBoxModel, frd: FRD, Tout, Tin, mask, p0, names, scales, bounds, max_nfev):
    """Starting values from the frequency-domain equation error ``(K + jw D - w^2 M) G - W``.

    Needs the full square FRF (all channels, invertible transforms and output
    matrix). For sampled data only lines below ``0.05 / dt`` are used, where
    the ZOH-discrete and the continuous responses nearly agree. Returns None
    when not applicable.
    """
    C = model.output_matrix
    if not mask.all() or Tout.shape[0] != Tout.shape[1] or Tin.shape[0] != Tin.shape[1] or C.shape[0] != C.shape[1]:
        return None
    try:
        G = np.linalg.inv(C) @ np.linalg.inv(Tout) @ frd.G @ np.linalg.inv(Tin)
    except np.linalg.LinAlgError:
        return None
    f = frd.freqs_hz
    keep = f <= (0.05 / frd.dt if frd.dt else np.inf)
    if keep.sum() < 3:
        return None
    G, w = G[keep], 2 * math.pi * f[keep]
    idx = [model.index(nm) for nm in names]
    W0 = np.asarray(model.matrices(p0)[3], dtype=float)
    wrow = 1.0 / np.maximum(np.linalg.norm(W0, axis=1), 1e-300)[:, None]

    def resid(M, D, K, W):
        H = K[None] + 1j * w[:, None, None] * D[None] - (w**2)[:, None, None] * M[None]
        E = (H @ G - W[None]) * wrow
        return np.concatenate([E.real.ravel(), E.imag.ravel()])

    def fn(z):
        p = _with(p0, idx, z * scales)
        mats, dmats = _derivatives(model, p, idx)
        r = resid(*mats)
        J = np.empty((r.size, len(idx)))
        for j, dm in enumerate(zip(*dmats)):
            dM, dD, dK, dW = dm
            H = dK[None] + 1j * w[:, None, None] * dD[None] - (w**2)[:, None, None] * dM[None]
            E = (H @ G - dW[None]) * wrow
            J[:, j] = np.concatenate([E.real.ravel(), E.imag.ravel()]) * scales[j]
        return r, J

    lo, hi = _bounds(model, names, scales, bounds)
    try:
        res = _least_squares(_Cache(fn), p0[idx] / scales, lo, hi, max_nfev)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return res.x if np.all(np.isfinite(res.x)) else None


def _frd_whitening(cov: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per frequency, ``L^-1`` of the real covariance of ``[Re e; Im e]`` (circular complex errors e)."""
    C = cov[:, keep][:, :, keep]
    R = 0.5 * np.block([[C.real, -C.imag], [C.imag, C.real]])
    R = 0.5 * (R + np.swapaxes(R, 1, 2))
    k2 = R.shape[1]
    R = R + np.eye(k2)[None] * (1e-12 * np.max(np.abs(np.diagonal(R, axis1=1, axis2=2)), axis=1))[:, None, None]
    L = np.linalg.cholesky(R)
    return np.linalg.inv(L)


@_single_threaded
def fit_frequency_domain(
    model: GreyBoxModel,
    frd: FRD,
    free: Iterable[str] | None = None,
    initial: Mapping[str, float] | np.ndarray | None = None,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    fix_unidentifiable: bool = True,
    rcond: float = 1e-7,
    max_nfev: int = 60,
    start: str = "equation-error",
) -> IdentificationResult:
    """Grey-box fit to frequency-response data ([Pechgraber2025] Section 5.3, Fig. 8).

    The residual of every fitted entry is ``(G_model - G_meas) / sigma`` (real
    and imaginary parts), ``sigma`` the FRD's standard deviation, or the
    magnitude ``|G_meas|`` (relative error) when the FRD has none.

    Parameters
    ----------
    model : GreyBoxModel
    frd : FRD
    free, initial, bounds, fix_unidentifiable, rcond, max_nfev
        As :func:`fit_time_domain`.
    start : {"equation-error", "initial"}
        Start from the equation-error estimate ``(K + jw D - w^2 M) G = W``
        (full square FRF only) or directly from ``initial``.

    Returns
    -------
    IdentificationResult
        ``nrmse`` per fitted channel ``G_ij``: ``||G_model - G_meas|| / ||G_meas||``.

    Notes
    -----
    The entries of an FRF estimated as ``Y U^-1`` are correlated at each
    frequency. With ``FRD.cov`` (as :func:`simulate_closed_loop_frf` returns,
    and netCDF FRD files keep) the residuals of each line are whitened with
    it, and the standard errors agree with a Monte Carlo over noise seeds;
    with per-entry ``std`` only (FRD CSV files) they are about 30 % optimistic
    in the same Monte Carlo.
    """
    t0 = time.perf_counter()
    requested = _resolve_free(model, free)
    p0 = _initial_vector(model, initial)
    f = frd.freqs_hz
    Tout = np.eye(model.n_out) if frd.output_transform is None else np.asarray(frd.output_transform, dtype=float)
    Tin = np.eye(model.n_in) if frd.input_transform is None else np.asarray(frd.input_transform, dtype=float)
    shape = (Tout.shape[0], Tin.shape[1])
    if frd.G.shape[1:] != shape:
        raise StageConfigError(f"FRD has {frd.G.shape[1:]} channels, the (transformed) model {shape}", "G")
    mask = np.ones(shape, dtype=bool) if frd.mask is None else frd.mask
    sigma = np.abs(frd.G) if frd.std is None else frd.std / math.sqrt(2.0)
    if np.any(sigma[:, mask] == 0):
        raise StageConfigError("FRD has zero entries in fitted channels; give std or mask them out", "G")
    wgt = 1.0 / sigma[:, mask]
    Lw = None if frd.cov is None else _frd_whitening(frd.cov, mask.ravel())

    def weigh(E: np.ndarray) -> np.ndarray:
        """Weighted residual (real vector) of the masked complex errors E (F, k)."""
        if Lw is None:
            E = E * wgt
            return np.concatenate([E.real.ravel(), E.imag.ravel()])
        x = np.concatenate([E.real, E.imag], axis=1)  # (F, 2k): [Re; Im] per frequency
        return np.einsum("fij,fj->fi", Lw, x).ravel()

    def build(names):
        idx = [model.index(nm) for nm in names]
        scales = _scales(model, p0, idx)

        def fn(z):
            p = p0.copy()
            p[idx] = z * scales
            G, dG = _frf_sens(model, p, idx, f, frd.dt)
            r = weigh((Tout @ G @ Tin - frd.G)[:, mask])
            J = np.empty((r.size, len(idx)))
            for j, d in enumerate(dG):
                J[:, j] = weigh((Tout @ d @ Tin)[:, mask]) * scales[j]
            return r, J

        return idx, scales, fn

    warnings: list[str] = []
    idx, scales, fn = build(requested)
    _, J0 = fn(p0[idx] / scales)
    partners: dict[str, tuple[str, ...]] = {}
    flagged, reasons = identifiability(J0, requested, rcond, partners)
    free_names = [nm for nm in requested if not (fix_unidentifiable and nm in flagged)]
    if not free_names:
        raise _none_identifiable(requested, reasons)
    if flagged and not fix_unidentifiable:
        warnings.append(f"unidentifiable parameters left free: {', '.join(flagged)}")
    idx, scales, fn = build(free_names)
    z0 = p0[idx] / scales
    start_from = "initial values"
    if start == "equation-error":
        z_ee = _frf_equation_error_start(model, frd, Tout, Tin, mask, p0, free_names, scales, bounds, max_nfev)
        if z_ee is not None:
            z0, start_from = z_ee, "equation-error estimate"
    elif start != "initial":
        raise StageConfigError(f"start must be 'equation-error' or 'initial', got {start!r}", "start")
    cache = _Cache(fn)
    lo, hi = _bounds(model, free_names, scales, bounds)
    res = _least_squares(cache, z0, lo, hi, max_nfev)
    p = p0.copy()
    p[idx] = res.x * scales
    r, J = fn(res.x)
    ssr = float(r @ r)
    cov_z, _ = _covariance(J, r.size - J.shape[1], ssr)
    cov = cov_z * np.outer(scales, scales)
    if frd.cov is None and frd.std is not None and frd.periods is not None and frd.periods > 3:
        cov = cov * (frd.periods - 2) / (frd.periods - 3)  # weights are sample variances (SML)
    elif frd.cov is None and frd.std is not None and frd.periods is not None:
        warnings.append(f"FRD std from only {frd.periods} periods: the standard errors are optimistic")
    if frd.std is None:
        warnings.append("FRD without std: relative-error weighting; standard errors assume equal relative noise")
    elif frd.cov is None and np.prod(shape) > 1:
        warnings.append("FRD with per-entry std but no covariance: the entries of an FRF estimated as Y U^-1 are "
                        "correlated, so the standard errors may be optimistic (about 30 % for the simulated "
                        "closed-loop measurement); netCDF FRD files keep the full covariance")
    flagged_after, reasons_after = identifiability(J, free_names, rcond)
    for nm in flagged_after:
        warnings.append(f"{nm} is not identifiable at the optimum: {reasons_after[nm]}")
    if any(nm not in free_names for nm in flagged):
        idx_r, scales_r, fn_r = build(requested)
        _, J_r = fn_r(p[idx_r] / scales_r)
        _update_reasons(reasons, partners, _relative_columns(J_r, p[idx_r], scales_r), requested, flagged, rcond)
    if not res.success:
        warnings.append(f"optimiser did not converge: {res.message}")
    Gm = Tout @ frequency_response(model, f, p, frd.dt) @ Tin
    nrmse = {}
    for i in range(shape[0]):
        for j in range(shape[1]):
            if mask[i, j]:
                nrmse[f"G{i + 1}{j + 1}"] = float(np.linalg.norm(Gm[:, i, j] - frd.G[:, i, j]) / np.linalg.norm(frd.G[:, i, j]))
    std = np.sqrt(np.abs(np.diag(cov)))
    ests = _estimates(model, requested, free_names, p, p0, std, warnings)
    conditional, combos = _conditional_report(model, p, flagged, partners, free_names, cov, warnings)
    return IdentificationResult(
        domain="freq",
        parameters=ests,
        free=tuple(free_names),
        covariance=cov,
        correlation=_correlation(cov),
        nrmse=nrmse,
        unidentifiable=tuple(flagged),
        reasons=reasons,
        noise_std={},
        x0=None,
        cost=float(res.cost),
        nfev=cache.count,
        success=bool(res.success),
        message=f"{res.message} (output error started from the {start_from})",
        elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings),
        model=model,
        p=p,
        frd=frd,
        conditional=conditional,
        combinations=combos,
    )


# ---------------------------------------------------------------------------
# simulated closed-loop FRF measurement (Section 5.3)
# ---------------------------------------------------------------------------
def _multisine(n_period: int, bins: np.ndarray, rms: float, rng: np.random.Generator) -> np.ndarray:
    k = np.arange(n_period)
    phases = rng.uniform(0, 2 * math.pi, bins.size)
    x = np.cos(2 * math.pi * np.outer(k, bins) / n_period + phases).sum(axis=1)
    return x * (rms / np.sqrt(np.mean(x**2)))


def simulate_closed_loop_frf(
    model: GreyBoxModel,
    values: Mapping[str, float] | np.ndarray | None = None,
    *,
    dt: float = 1e-3,
    period_samples: int = 4096,
    periods: int = 10,
    transient_periods: int = 2,
    f_min: float = 1.0,
    f_max: float = 150.0,
    n_lines: int = 80,
    amplitude: float = 0.2,
    bandwidth_hz: float = 3.0,
    noise: Sequence[float] | np.ndarray | None = None,
    seed: int = 0,
    output_transform: np.ndarray | None = None,
    input_transform: np.ndarray | None = None,
) -> tuple[FRD, dict[str, Any]]:
    """Simulate the closed-loop FRF measurement of [Pechgraber2025] Section 5.3.

    The platform is held by a low-bandwidth decentralised PD controller in the
    coordinates (``f_q = -diag(M) (w_c^2 q + 2 zeta w_c q')``, derivative filtered,
    Tustin-discretised, mapped to the actuators by ``W^-1``). A random-phase
    multisine ``r`` is added to one actuator force at a time (three experiments);
    the plant input ``u`` and the measured outputs ``y`` (with white sensor noise)
    are recorded. Per excited frequency,

        G = T_yr T_ur^-1 = (G S_i)(S_i)^-1,

    with ``T_yr = Y R^-1`` and the input sensitivity ``S_i = T_ur = U R^-1``
    estimated from the period-averaged spectra ([Pechgraber2025] ref. [26],
    closed-loop FRF identification). The estimate is the ZOH-discrete plant, so
    the returned FRD carries ``dt``.

    Parameters
    ----------
    model : GreyBoxModel
    values : mapping or ndarray, optional
        True parameters of the simulated plant (default: nominal).
    dt : float
        Sample time [s].
    period_samples, periods, transient_periods : int
        Multisine period length, periods averaged, periods discarded.
    f_min, f_max : float
        Excited band [Hz].
    n_lines : int
        Number of (log-spaced) excited lines.
    amplitude : float
        RMS of the excitation of each actuator [N].
    bandwidth_hz : float
        Bandwidth of the stabilising controller [Hz].
    noise : sequence of float or ndarray (n_out, n_out), optional
        Sensor noise of the outputs [SI]: standard deviations or a covariance
        (:func:`sensor_noise_cov`); None: noise-free.
    seed : int
        Seed of the phases and the noise.
    output_transform, input_transform : ndarray, optional
        Report the FRF in other coordinates, ``T_out G T_in`` (e.g. the decoupled
        plant of Fig. 8: ``U^-1`` and ``W_r^-1 U^-T``, Eq. (27)); the FRD carries
        them so that a fit uses them.

    Returns
    -------
    frd : FRD
        With ``cov`` and ``std`` when there is noise: the error of each line is
        linear in the averaged noise spectra, ``dG = N U^-1``; the white sensor
        noise's spectral covariance is estimated from the residuals
        ``Y_p - G U_p`` pooled over periods, lines and experiments.
    info : dict
        ``controller_bandwidth_hz``, ``periods``, ``lines``, ``max_cart_force`` is not
        computed here (see :func:`stagelab.dualstage.identify_experiment`).
    """
    from scipy.signal import cont2discrete

    from stagelab.dualstage._lsim import lsim

    rng = np.random.default_rng(seed)
    p = values if isinstance(values, np.ndarray) else model.vector(values)
    M, _, _, W = (np.asarray(a, dtype=float) for a in model.matrices(p))
    A, B, Cx = model.state_space(p)
    Ad, Bd = zoh(A, B, dt)
    nq = model.n_q
    ny = model.n_out
    nu = model.n_in
    wc = 2 * math.pi * bandwidth_hz
    wf = 10 * wc
    m = np.diag(M)
    kp = m * wc**2
    kd = 2 * 0.7 * m * wc
    # PD with filtered derivative per coordinate: out = kp e + kd (wf e - wf^2 xc), xc' = -wf xc + e
    Ac = -wf * np.eye(nq)
    Bc = np.eye(nq)
    Cc = np.diag(-kd * wf**2)
    Dc = np.diag(kp + kd * wf)
    Acd, Bcd, Ccd, Dcd, _ = cont2discrete((Ac, Bc, Cc, Dc), dt, method="bilinear")
    Cp = np.linalg.pinv(model.output_matrix)
    Wi = np.linalg.solve(W, np.eye(nq)) if W.shape[0] == W.shape[1] else np.linalg.pinv(W)
    # controller from measured y: e = -Cp y; u_c = Wi (Ccd xc + Dcd e)
    Bk = -Bcd @ Cp
    Ck = Wi @ Ccd
    Dk = -Wi @ Dcd @ Cp
    n = Ad.shape[0]
    nc = Acd.shape[0]
    Acl = np.block([[Ad + Bd @ Dk @ Cx, Bd @ Ck], [Bk @ Cx, Acd]])
    Bcl = np.block([[Bd, Bd @ Dk], [np.zeros((nc, nu)), Bk]])
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        raise ModelError(f"the {bandwidth_hz} Hz stabilising controller does not stabilise the plant; lower bandwidth_hz")
    f0 = 1.0 / (period_samples * dt)
    k_lo = max(1, int(math.ceil(f_min / f0)))
    k_hi = min(period_samples // 2 - 1, int(math.floor(f_max / f0)))
    if k_hi <= k_lo:
        raise StageConfigError(f"no excited line between {f_min} and {f_max} Hz at resolution {f0:.3g} Hz")
    bins = np.unique(np.round(np.geomspace(k_lo, k_hi, n_lines)).astype(int))
    total = periods + transient_periods
    N = total * period_samples
    if noise is None:
        Lnoise = np.zeros((ny, ny))
    else:
        Lnoise = np.linalg.inv(_whitening(noise, ny))  # Cholesky factor of the covariance
    Yf = np.empty((periods, bins.size, ny, nu), dtype=complex)
    Uf = np.empty((periods, bins.size, nu, nu), dtype=complex)
    for e in range(nu):
        r1 = _multisine(period_samples, bins, amplitude, rng)
        r = np.zeros((N, nu))
        r[:, e] = np.tile(r1, total)
        nz = rng.standard_normal((N, ny)) @ Lnoise.T
        X = lsim(Acl, Bcl, np.ascontiguousarray(np.hstack([r, nz])), np.zeros(n + nc))
        y = X[:, :n] @ Cx.T + nz
        uu = r + X[:, n:] @ Ck.T + (X[:, :n] @ Cx.T + nz) @ Dk.T
        ys = y[transient_periods * period_samples :].reshape(periods, period_samples, ny)
        us = uu[transient_periods * period_samples :].reshape(periods, period_samples, nu)
        Yf[:, :, :, e] = np.fft.fft(ys, axis=1)[:, bins, :]
        Uf[:, :, :, e] = np.fft.fft(us, axis=1)[:, bins, :]
    Ybar = Yf.mean(axis=0)
    Ubar = Uf.mean(axis=0)
    Tout = np.eye(ny) if output_transform is None else np.asarray(output_transform, dtype=float)
    Tin = np.eye(nu) if input_transform is None else np.asarray(input_transform, dtype=float)
    Binv = np.linalg.inv(Ubar)
    Gq = Ybar @ Binv
    G = Tout @ Gq @ Tin
    std = None
    cov = None
    if np.any(Lnoise != 0) and periods > 1:
        # G_hat = G + N U^-1 with N the period-averaged sensor-noise spectra: the error of
        # each line is linear in N. The sensor noise is white, so its spectral covariance
        # is estimated once, pooled over periods, lines and experiments, from the
        # residuals Y_p - G_hat U_p; then, per line (row-major vec),
        # cov(vec dG) = (T_out S T_out^T) kron (C^T conj(C)) / P,  C = U^-1 T_in.
        Ep = Yf - Gq[None] @ Uf
        S = np.einsum("pfie,pfje->ij", Ep, Ep.conj()) / ((periods - 1) * bins.size * nu)
        Sy = Tout @ S @ Tout.T
        Cm = Binv @ Tin
        CC = np.einsum("fei,fej->fij", Cm, Cm.conj())  # C^T conj(C)
        cov = np.einsum("ab,fij->faibj", Sy, CC).reshape(bins.size, Sy.shape[0] * CC.shape[1], -1) / periods
        std = np.sqrt(np.abs(np.diagonal(cov, axis1=1, axis2=2))).reshape(G.shape)
        std = np.maximum(std, 1e-12 * np.abs(G).max())
    info = {
        "controller_bandwidth_hz": bandwidth_hz,
        "periods": periods,
        "transient_periods": transient_periods,
        "lines": int(bins.size),
        "resolution_hz": f0,
        "amplitude_rms_N": amplitude,
        "method": "closed-loop, G = T_yr T_ur^-1 ([Pechgraber2025] Section 5.3, ref. [26])",
    }
    return FRD(bins * f0, G, dt=dt, std=std, cov=cov,
               output_transform=output_transform, input_transform=input_transform), info


# ---------------------------------------------------------------------------
# the dual-stage model ([Pechgraber2025] Eq. (23))
# ---------------------------------------------------------------------------
def _dualstage(stage):
    from stagelab.dualstage.params import DualStage

    if isinstance(stage, DualStage):
        return stage
    return DualStage.load(stage)


def stage_parameters(stage) -> dict[str, float]:
    """The parameter vector of the generated dual-stage code from a stage, by name [SI].

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
        Bundled name, path of a ``kind = "dualstage"`` stage file, or a loaded stage.
    """
    from stagelab.dualstage.model._generated import PARAM_NAMES

    st = _dualstage(stage)
    return dict(zip(PARAM_NAMES, (float(v) for v in st.param_vector())))


def _stiction_matrices(p: np.ndarray):
    # [Pechgraber2025] Eq. (23), derived (stagelab.dualstage.model.linear); keeps the dtype (complex step)
    from stagelab.dualstage.model.linear import linear_matrices_from_vector

    return linear_matrices_from_vector(p, "stiction")


def stiction_model(stage="pechgraber2025", values: Mapping[str, float] | None = None) -> GreyBoxModel:
    """The stiction-regime model of [Pechgraber2025] Eq. (23) as a :class:`GreyBoxModel`.

    Coordinates and outputs ``q_r = [y1, y2, theta]``, inputs ``F_a, F_b, F_c``;
    the matrices come from the SymPy-derived code
    (:func:`stagelab.dualstage.model.linear.linear_matrices_from_vector`), evaluated for
    any parameter vector (also complex, for the complex-step sensitivities).
    Geometry (a, b, c, d, B) and g are fixed by the stage as in the paper (Section 4).

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    values : mapping, optional
        Parameter values [SI] replacing the stage's.
    """
    from stagelab.dualstage.model._generated import PARAM_NAMES

    vals = stage_parameters(stage)
    for k, v in (values or {}).items():
        if k not in vals:
            raise StageConfigError(f"unknown parameter {k!r}; expected one of {', '.join(PARAM_NAMES)}", k)
        vals[k] = float(v)
    i = {n: PARAM_NAMES.index(n) for n in ("m_p", "y_g", "J_xx", "J_zz")}
    # [Pechgraber2025] Eq. (25), derived: J_xx enters only M33 = J_xx + m_p (y_g^2 + z_g^2), J_zz only
    # J_zz + m_p (x_g^2 + y_g^2) in m1, m2 -- and y_g only there: these sums are what stiction data fix
    combinations = {
        "J_xx + m_p*y_g**2": (lambda p: p[i["J_xx"]] + p[i["m_p"]] * p[i["y_g"]] ** 2, "kg*m**2"),
        "J_zz + m_p*y_g**2": (lambda p: p[i["J_zz"]] + p[i["m_p"]] * p[i["y_g"]] ** 2, "kg*m**2"),
    }
    return GreyBoxModel(
        names=tuple(PARAM_NAMES),
        nominal=np.array([vals[n] for n in PARAM_NAMES]),
        combinations=combinations,
        matrices=_stiction_matrices,
        output_matrix=np.eye(3),
        input_names=("F_a", "F_b", "F_c"),
        output_names=("y1", "y2", "theta"),
        units=dict(PARAMETER_UNITS),
        positive=_POSITIVE,
        label="[Pechgraber2025] Eq. (23), stiction regime",
    )


def sensor_noise_cov(stage, noise: float) -> np.ndarray:
    """Covariance of the measured ``[y1, y2, theta]`` for white noise ``noise`` [m] on each beam.

    The three interferometer beams read ``s = C_ifm q_r``
    (:meth:`stagelab.dualstage.params.DualStage.interferometer_matrix`; the beam
    layout is an assumption of the stage file, the paper gives only B_ifm and
    H_ifm, Table 1), so ``q_r = C_ifm^-1 s`` carries ``noise^2 C_ifm^-1 C_ifm^-T``:
    theta is about ``sqrt(2) noise / H_ifm`` and correlated (about 0.7) with y1.
    """
    st = _dualstage(stage)
    Ci = np.linalg.inv(st.interferometer_matrix())
    return float(noise) ** 2 * (Ci @ Ci.T)


def sensor_noise_std(stage, noise: float) -> np.ndarray:
    """Standard deviations of the measured ``[y1, y2, theta]`` (see :func:`sensor_noise_cov`) [m, m, rad]."""
    return np.sqrt(np.diag(sensor_noise_cov(stage, noise)))


def simulate_record(
    stage,
    inputs,
    *,
    noise: float = 0.0,
    seed: int = 0,
    values: Mapping[str, float] | None = None,
):
    """What the rig would record for ``inputs``: the stiction model plus seeded sensor noise.

    The stand-in for a measurement (no measured data of [Pechgraber2025] is
    available): the linear stiction-regime model (Eq. (23)) simulated exactly
    (ZOH) from rest, and white Gaussian noise of ``noise`` [m] on each of the
    three interferometer beams, mapped to ``y1, y2, theta`` through the beam
    layout (:func:`sensor_noise_cov`). Valid while the cart forces stay below
    the stiction force (see :mod:`stagelab.dualstage.identify_experiment`).
    The nonlinear closed-loop simulator (:mod:`stagelab.dualstage.sim.simulate`)
    is not used: it runs the platform under position control, whereas Fig. 6
    applies open-loop force steps.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    inputs : IORecord
        Uniformly sampled actuator forces.
    noise : float
        Interferometer noise per beam [m] (standard deviation).
    seed : int
    values : mapping, optional
        Parameter values [SI] replacing the stage's (the "true" plant).

    Returns
    -------
    IORecord
        With outputs; the carts are held (stiction), so no cart columns.
    """
    inputs.require_uniform()
    st = _dualstage(stage)
    model = stiction_model(st, values)
    y = simulate_outputs(model, inputs.inputs, inputs.dt)
    sig = sensor_noise_std(st, noise)
    if noise > 0:
        L = np.linalg.cholesky(sensor_noise_cov(st, noise))
        y = y + np.random.default_rng(seed).standard_normal(y.shape) @ L.T
    return inputs.with_outputs(
        y,
        source="simulated: [Pechgraber2025] Eq. (23) stiction model, exact ZOH, from rest (not a measurement)",
        stage=st.name,
        noise=f"{noise:.6g} m per interferometer beam (y1: {sig[0]:.3g} m, theta: {sig[2]:.3g} rad), seed {seed}",
    )


def identified_stage_toml(stage, result: IdentificationResult) -> str:
    """The stage file with the estimates written in, tagged ``source = "identified"``.

    Each estimated parameter becomes
    ``k1 = {value = "47213.2 N/m", source = "identified", note = "... +- std ..."}``;
    everything else is copied unchanged (comments are not kept).
    """
    import copy

    from stagelab.config import load_stage

    doc = load_stage(stage)
    data = copy.deepcopy(doc.data)
    data["name"] = f"{doc.name}-identified"
    if "description" in data:
        data["description"] = f"{data['description']}; parameters identified ({result.domain} domain, stagelab)"
    for est in result.parameters:
        if not est.estimated or est.name not in STAGE_KEYS:
            continue
        table, key = STAGE_KEYS[est.name].split(".")
        data.setdefault(table, {})
        std = f" +- {est.std:.4g} {est.unit}" if est.std is not None else ""
        held = result.conditional.get(est.name, ())
        given = "".join(f"; given the held {h} = {result.value(h):.6g} {result.model.unit(h)} (unidentifiable), "
                        "not determined on its own" for h in held)
        data[table][key] = toml_writer.tagged(
            toml_writer.quantity(est.value, est.unit), "identified",
            f"stagelab dualstage identify ({result.domain} domain){std}; initial {est.initial:.6g} {est.unit}{given}")
    return toml_writer.dumps(data)
