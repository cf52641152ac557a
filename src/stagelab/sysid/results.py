"""Result objects of the grey-box fits: one estimate, and the whole fit with its statistics."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from html import escape
from typing import Any

import numpy as np

from stagelab.errors import FitError, ModelError
from stagelab.linear.frd import FRD
from stagelab.sysid.model import GreyBoxModel

__all__ = ["ParameterEstimate", "IdentificationResult", "format_value", "MIN_FIT_PERCENT"]

#: Smallest fit [%] (``100 (1 - NRMSE)``, MATLAB's FitPercent) of every output a result must reach to be
#: written out (:meth:`IdentificationResult.require_acceptable`, ``stagelab dualstage identify --min-fit``).
MIN_FIT_PERCENT = 50.0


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
    """Result of a grey-box fit (e.g. [Pechgraber2025] Section 4).

    The time- and frequency-domain fits both return it; each estimate carries
    its standard deviation where the Jacobian at the optimum allows one.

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
    frd: FRD | None = None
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
            "fit_percent": self.fit_percent,  # MATLAB's FitPercent, 100 (1 - NRMSE)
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

    @property
    def converged(self) -> bool:
        """Whether the optimiser met its convergence tolerances (``success``), not just stopped."""
        return bool(self.success)

    @property
    def fit_percent(self) -> dict[str, float]:
        """``100 (1 - NRMSE)`` per output or channel [%] (MATLAB's FitPercent)."""
        return {k: 100.0 * (1.0 - v) for k, v in self.nrmse.items()}

    def failure(self, min_fit: float = MIN_FIT_PERCENT) -> str | None:
        """Why the result must not be used (not converged, or a fit below ``min_fit`` [%]); None if it may."""
        if not self.converged:
            return f"the fit did not converge ({self.message.split(' (')[0]}) after {self.nfev} evaluations"
        low = {k: v for k, v in self.fit_percent.items() if math.isfinite(v) and v < min_fit}
        if low:
            shown = ", ".join(f"{k} {v:.8g} %" for k, v in low.items())
            return f"the fit is below the threshold of {min_fit:.10g} %: {shown}"
        return None

    def require_acceptable(self, min_fit: float = MIN_FIT_PERCENT) -> None:
        """Raise :class:`~stagelab.errors.FitError` if :meth:`failure` gives a reason."""
        why = self.failure(min_fit)
        if why is not None:
            raise FitError(why)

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
                lines.append(f"  {e.name:5s} = {format_value(e.value, e.std)}{std} {e.unit}{rel}   (initial {e.initial:.6g}){cond}")
            else:
                lines.append(f"  {e.name:5s} = {e.value: .6g} {e.unit}   held: {self.reasons.get(e.name, 'fixed')}")
        for k, c in self.combinations.items():
            lines.append(f"  {k} = {format_value(c['value'], c['std'])} +- {c['std']:.2g} {c['unit']}   (identifiable combination)")
        lines.append("  nrmse: " + ", ".join(f"{k} {v:.3g}" for k, v in self.nrmse.items()))
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)

    __str__ = __repr__

    def _repr_html_(self) -> str:
        """Jupyter: the estimates as an HTML table, then combinations, NRMSE and warnings."""
        def row(cells, tag="td"):
            return "<tr>" + "".join(f"<{tag}>{escape(str(c))}</{tag}>" for c in cells) + "</tr>"

        out = [f"<p><b>IdentificationResult</b>: {escape(self._header())}</p>", "<table>",
               row(["name", "value", "std", "unit", "initial", "status"], "th")]
        for e in self.parameters:
            out.append(row([e.name, format_value(e.value, e.std), "" if e.std is None else f"{e.std:.3g}", e.unit,
                            f"{e.initial:.6g}", self.status(e.name)]))
        for k, c in self.combinations.items():
            out.append(row([k, format_value(c["value"], c["std"]), f"{c['std']:.3g}", c["unit"], "", "identifiable combination"]))
        out.append("</table>")
        out.append("<p>NRMSE: " + escape(", ".join(f"{k} {v:.3g}" for k, v in self.nrmse.items())) + "</p>")
        for n in self.unidentifiable:
            out.append(f"<p>unidentifiable: {escape(n)}: {escape(self.reasons.get(n, ''))}</p>")
        for w in self.warnings:
            out.append(f"<p>warning: {escape(w)}</p>")
        return "\n".join(out)


def format_value(value: float, std: float | None) -> str:
    """``value`` with digits down to the second significant digit of ``std`` (6 significant without std)."""
    if std is None or not math.isfinite(std) or std <= 0 or value == 0:
        return f"{value:.6g}"
    digits = int(math.floor(math.log10(abs(value)))) - int(math.floor(math.log10(std))) + 2
    return f"{value:.{max(2, min(digits, 15))}g}"
