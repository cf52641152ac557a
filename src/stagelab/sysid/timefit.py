"""Output-error grey-box fit in the time domain (e.g. [Pechgraber2025] Section 4, Fig. 6).

The model is simulated *exactly* at the record's sample times: zero-order-hold
discretisation of ``x' = A(p) x + B(p) u`` by the matrix exponential (Van
Loan's block form gives the exact parameter derivatives of Ad, Bd as well),
and the output error ``y_meas - C x`` (whitened with the estimated noise
covariance) is minimised with scipy's trust-region reflective least squares.
The sensitivities are analytic: dM, dD, dK, dW by the complex step through
the model's (complex-safe) matrix function, then the forward sensitivity
recursion of the discrete system (:mod:`stagelab.sysid._lsim`). The initial
state is estimated along with the parameters. Because lightly damped modes
make the output-error cost far from convex, the fit starts from an
equation-error estimate and passes through one-step predictors with fixed
observer gains (shrinking the predictor's memory) before the output error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy.signal import butter, place_poles, sosfiltfilt

from stagelab.errors import StageConfigError
from stagelab.linear.discretize import zoh, zoh_sensitivities
from stagelab.linear.state_space import second_order_sensitivities
from stagelab.sysid._lsim import lsim_sens
from stagelab.sysid.identifiability import (conditional_report, correlation, covariance, estimates_of, identifiability,
                                            none_identifiable, relative_columns, update_reasons)
from stagelab.sysid.leastsq import (START_FACTOR, EvalCache, initial_vector, least_squares, parameter_bounds,
                                    parameter_scales, plausible, resolve_free, starting_estimate, whitening, with_values)
from stagelab.sysid.model import GreyBoxModel, derivatives, simulate_outputs
from stagelab.sysid.results import IdentificationResult
from stagelab.sysid.threads import single_threaded

__all__ = ["fit_time_domain"]

Residuals = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@single_threaded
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
    """Output-error grey-box fit to sampled input/output data (e.g. [Pechgraber2025] Section 4, Fig. 6).

    Named stages: :func:`_prepare` (data, weights, scales), :meth:`_Problem.build`
    (simulate -> residuals, with analytic sensitivities), :func:`_select_free`
    (identifiability at the initial point), :func:`_starting_values` (equation
    error, then the predictor continuation), :func:`_solve` (output error,
    maximum-likelihood reweighting), :func:`_summarise` (statistics and result).

    Parameters
    ----------
    model : GreyBoxModel
        E.g. :func:`stagelab.dualstage.identify.stiction_model` of a stage.
    record : IORecord
        Uniformly sampled data with outputs (``t``, ``dt``, ``inputs``, ``outputs``,
        ``require_uniform()``, e.g. :class:`stagelab.dualstage.iodata.IORecord`);
        NaN output samples are skipped (the simulation runs through them).
    free : iterable of str, optional
        Parameters to estimate (default: the model's ``candidates``).
    initial : mapping or ndarray, optional
        Initial values by name over the nominal ones (or a full vector) [SI].
    initial_state : {"estimate", "zero"}
        Estimate ``x0 = [q(0), q'(0)]`` with the parameters, or start at rest.
    bounds : mapping of name to (low, high), optional
        [SI]; default ``(0, inf)`` for the model's ``positive`` parameters, free otherwise.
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
    t0 = time.perf_counter()
    prob = _prepare(model, record, free, initial, initial_state, noise, every, bounds)
    warnings: list[str] = list(getattr(record, "warnings", ()))  # how the record was prepared (resampling)
    warnings += list(model.record_check(record)) if model.record_check is not None else []
    flagged, reasons, partners, free_names = _select_free(prob, rcond, fix_unidentifiable, warnings)
    z_p, start_from, nfev = _starting_values(prob, free_names, start, horizons, bounds, max_nfev, warnings)
    sol = _solve(prob, free_names, z_p, noise is not None, bounds, max_nfev)
    return _summarise(prob, sol, free_names, flagged, reasons, partners, fix_unidentifiable, rcond, nfev + sol.nfev,
                      start_from, warnings, t0)


@dataclass
class _Problem:
    """A prepared time-domain fit: the data as arrays, the initial values, weights and scales."""

    model: GreyBoxModel
    record: Any
    dt: float
    u: np.ndarray
    y: np.ndarray
    mask: np.ndarray
    ym: np.ndarray
    requested: list[str]
    p0: np.ndarray
    n_x0: int
    x_scale: np.ndarray
    spread: np.ndarray
    Wt: np.ndarray
    y_filled: np.ndarray
    x_rest: np.ndarray
    every: int

    @property
    def full(self) -> bool:
        """Whether every output sample is present."""
        return bool(self.mask.all())

    def build(self, names: Sequence[str], Wt: np.ndarray, L: np.ndarray | None = None,
              use: np.ndarray | None = None) -> tuple[list[int], np.ndarray, Residuals]:
        """Residual/Jacobian of the free ``names``: simulate, then weigh the output error.

        With an observer gain L the one-step predictor
        ``x[k+1] = (Ad - L Cx) x[k] + Bd u[k] + L y[k]`` (L fixed) replaces the
        simulation. ``use`` (N, n_out) overrides which samples enter the residual.
        """
        model, every = self.model, self.every
        use_mask = (self.mask if use is None else use)[::every]
        use_full = bool(use_mask.all())
        diag = np.diag(Wt)
        if not use_full:
            Wt = np.diag(diag)  # NaN gaps: per-output weights only
        idx = [model.index(nm) for nm in names]
        scales = parameter_scales(model, self.p0, idx)
        n_x = self.n_x0 if L is None else 0
        uu = self.u if L is None else np.ascontiguousarray(np.hstack([self.u, self.y_filled]))
        ym_fit = np.ascontiguousarray(self.ym[::every])

        def fn(z: np.ndarray):
            X, S = self._simulate(idx, scales, z, n_x, L, uu)
            return _residuals(model, X, S, ym_fit, Wt, diag, use_full, use_mask, scales, len(idx))

        return idx, scales, fn

    def _simulate(self, idx, scales, z, n_x, L, uu):
        """States and their sensitivities at ``z`` (parameters, then the scaled initial state if estimated)."""
        model, P, n = self.model, len(idx), 2 * self.model.n_q
        p = self.p0.copy()
        p[idx] = z[:P] * scales
        x0 = z[P:] * self.x_scale if n_x else (np.zeros(n) if L is None else self.x_rest)
        mats, dmats = derivatives(model, p, idx)
        A, B, dA, dB = second_order_sensitivities(mats, dmats)
        Ad, Bd, dAd, dBd = zoh_sensitivities(A, B, dA, dB, self.dt)
        if L is not None:
            Ad = Ad - L @ model._cx()
            Bd = np.hstack([Bd, L])
            dBd = np.concatenate([dBd, np.zeros((P, n, L.shape[1]))], axis=2)
        if n_x:
            dAd = np.concatenate([dAd, np.zeros((n, n, n))])
            dBd = np.concatenate([dBd, np.zeros((n, n, Bd.shape[1]))])
            dx0 = np.zeros((P + n, n))
            dx0[P:] = np.diag(self.x_scale)
        else:
            dx0 = np.zeros((P, n))
        # contiguous Ad, Bd (zoh_sensitivities returns views): one compiled signature with or without L
        return lsim_sens(np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), dAd, dBd, uu, x0, dx0, self.every)


def _residuals(model, X, S, ym_fit, Wt, diag, use_full, use_mask, scales, P):
    """Weighted output error and its Jacobian from the states X and sensitivities S."""
    C = model.output_matrix
    c_is_eye = C.shape[0] == C.shape[1] and np.array_equal(C, np.eye(C.shape[0]))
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


def _prepare(model: GreyBoxModel, record, free, initial, initial_state: str, noise, every, bounds=None) -> _Problem:
    """Check the record against the model; arrays, initial values, output weights and state scales."""
    if initial_state not in ("estimate", "zero"):
        raise StageConfigError(f"initial_state must be 'estimate' or 'zero', got {initial_state!r}", "initial_state")
    if not getattr(record, "has_outputs", False):
        raise StageConfigError("the record has no outputs to fit (it is an input file)", "outputs")
    record.require_uniform()
    u = np.ascontiguousarray(record.inputs, dtype=float)
    y = np.asarray(record.outputs, dtype=float)
    mask = np.isfinite(y)
    if u.shape[1] != model.n_in or y.shape[1] != model.n_out:
        raise StageConfigError(f"record has {u.shape[1]} inputs / {y.shape[1]} outputs, the model {model.n_in} / {model.n_out}")
    ym = np.where(mask, y, 0.0)
    requested = resolve_free(model, free)
    p0 = initial_vector(model, initial, bounds)
    n = 2 * model.n_q
    Cpinv = np.linalg.pinv(model.output_matrix)
    q_rms = np.sqrt(np.mean((ym @ Cpinv.T) ** 2, axis=0)) + 1e-30
    x_scale = np.concatenate([q_rms, q_rms * 2 * math.pi * 10.0])
    # output weighting: r_k = L (y_k - y_sim_k), L = chol(Sigma)^-1 (prewhitening)
    spread = np.array([np.std(y[mask[:, i], i]) for i in range(model.n_out)])
    spread = np.where(spread > 0, spread, 1.0)
    Wt = whitening(noise, model.n_out) if noise is not None else np.diag(1.0 / spread)
    # NaN gaps bridged linearly -- only for the starting stages (equation error,
    # observer input); the output-error fit skips the missing samples.
    y_filled = np.ascontiguousarray(_bridge_gaps(y, mask))
    x_rest = np.concatenate([ym[0] @ Cpinv.T, np.zeros(model.n_q)])
    # long records (a rig at 10 kHz): simulate every sample, fit every k-th
    every = int(every) if every else max(1, int(math.ceil(y.shape[0] / 50_000)))
    if every < 1:
        raise StageConfigError(f"every must be a positive integer, got {every}", "every")
    return _Problem(model, record, record.dt, u, y, mask, ym, requested, p0, n if initial_state == "estimate" else 0,
                    x_scale, spread, Wt, y_filled, x_rest, every)


def _select_free(prob: _Problem, rcond: float, fix_unidentifiable: bool, warnings: list[str]):
    """Identifiability at the initial point: the flagged parameters, why, their partners and the names to fit."""
    idx, scales, fn = prob.build(prob.requested, prob.Wt)
    z_init = np.concatenate([prob.p0[idx] / scales, np.zeros(prob.n_x0)])
    _, J0 = fn(z_init)
    partners: dict[str, tuple[str, ...]] = {}
    flagged, reasons = identifiability(J0[:, : len(idx)], prob.requested, rcond, partners)
    free_names = [nm for nm in prob.requested if not (fix_unidentifiable and nm in flagged)]
    if flagged and not fix_unidentifiable:
        warnings.append(f"unidentifiable parameters left free: {', '.join(flagged)}")
    if not free_names:
        raise none_identifiable(prob.requested, reasons)
    return flagged, reasons, partners, free_names


def _starting_values(prob: _Problem, free_names, start: str, horizons, bounds, max_nfev: int, warnings: list[str]):
    """Scaled starting values of the output-error fit: equation error, then the predictor continuation."""
    z_p = None
    start_from = "initial values"
    idx, scales, _ = prob.build(free_names, prob.Wt)
    if start == "equation-error":
        z_p = _equation_error_start(prob.model, prob.u, prob.y_filled, prob.dt, prob.p0, free_names, scales, bounds,
                                    max_nfev, prob.mask.all(axis=1))
        if z_p is not None and not plausible(z_p, prob.p0[idx]):
            warnings.append(f"equation-error start rejected: it moved parameters beyond a factor {START_FACTOR:g} "
                            "of their initial values (the data may not follow the model)")
            z_p = None
        if z_p is not None:
            start_from = "equation-error estimate"
    elif start != "initial":
        raise StageConfigError(f"start must be 'equation-error' or 'initial', got {start!r}", "start")
    if z_p is None:
        z_p = prob.p0[idx] / scales
    z_p, nfev = _continuation(prob, free_names, z_p, horizons, bounds, max_nfev, warnings)
    return z_p, start_from, nfev


def _continuation(prob: _Problem, free_names, z_p, horizons, bounds, max_nfev: int, warnings: list[str]):
    """One-step predictors of shrinking memory before the output error.

    Each has a fixed observer gain whose error dynamics decay in tau (the modes
    shifted left by 1/tau). Lightly damped modes make the output-error cost very
    non-convex (a 1 % frequency error drifts the phase of a 36 Hz, tau = 1 s
    mode by radians); short predictors see only a few periods at a time, where
    the cost is nearly quadratic.
    """
    total_nfev = 0
    for tau in horizons or ():
        idx, scales, _ = prob.build(free_names, prob.Wt)
        L = _observer_gain(prob.model, with_values(prob.p0, idx, z_p * scales), prob.dt, float(tau))
        if L is None:
            break
        use = None
        if not prob.full:  # the observer is fed bridged samples in a gap: skip the gap and 3 tau after it
            n_after = int(math.ceil(3 * tau / prob.dt))
            gap = ~prob.mask.all(axis=1)
            spread_gap = np.convolve(gap.astype(float), np.ones(n_after + 1), mode="full")[: gap.size] > 0
            use = prob.mask & ~spread_gap[:, None]
        _, _, fn_obs = prob.build(free_names, prob.Wt, L, use)
        lo, hi = parameter_bounds(prob.model, free_names, scales, bounds)
        cache = EvalCache(fn_obs)
        r_obs = least_squares(cache, z_p, lo, hi, max_nfev)
        total_nfev += cache.count
        if not plausible(r_obs.x, prob.p0[idx]):
            warnings.append(f"predictor stage tau = {tau:g} s rejected: it moved parameters beyond a factor "
                            f"{START_FACTOR:g} of their initial values")
            break
        z_p = r_obs.x
    return z_p, total_nfev


@dataclass
class _Solution:
    """The output-error optimum: optimiser result, scaled parameters and initial state, the residual function."""

    res: Any
    z_p: np.ndarray
    z_x0: np.ndarray
    idx: list[int]
    scales: np.ndarray
    fn: Residuals
    Wt: np.ndarray
    nfev: int


def _solve(prob: _Problem, free_names, z_p, noise_given: bool, bounds, max_nfev: int) -> _Solution:
    """Output-error fit; without a given noise, a second pass prewhitens with the residual covariance of the first."""
    model, Wt = prob.model, prob.Wt
    z_x0 = np.zeros(prob.n_x0)
    res = None
    total_nfev = 0
    passes = 1 if noise_given else 2
    for k in range(passes):
        idx, scales, fn = prob.build(free_names, Wt)
        cache = EvalCache(fn)
        lo, hi = parameter_bounds(model, free_names, scales, bounds)
        lo = np.concatenate([lo, np.full(prob.n_x0, -np.inf)])
        hi = np.concatenate([hi, np.full(prob.n_x0, np.inf)])
        res = least_squares(cache, np.concatenate([z_p, z_x0]), lo, hi, max_nfev)
        total_nfev += cache.count
        z_p, z_x0 = res.x[: len(idx)], res.x[len(idx) :]
        if k + 1 < passes:
            # maximum-likelihood reweighting: the residual covariance (floored for noise-free data)
            E = simulate_outputs(model, prob.u, prob.dt, with_values(prob.p0, idx, z_p * scales),
                                 z_x0 * prob.x_scale if prob.n_x0 else None) - prob.y
            if prob.full:
                Sigma = E.T @ E / E.shape[0]
            else:
                Sigma = np.diag([np.nanmean(E[:, i] ** 2) for i in range(model.n_out)])
            Sigma = Sigma + np.diag((1e-9 * prob.spread) ** 2)
            Wt = whitening(Sigma, model.n_out)
    return _Solution(res, z_p, z_x0, idx, scales, fn, Wt, total_nfev)


def _fit_quality(prob: _Problem, sim: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
    """NRMSE and residual standard deviation per output."""
    nrmse, noise_out = {}, {}
    for i, name in enumerate(prob.model.output_names):
        yi = prob.y[prob.mask[:, i], i]
        ei = yi - sim[prob.mask[:, i], i]
        denom = np.linalg.norm(yi - yi.mean())
        nrmse[name] = float(np.linalg.norm(ei) / denom) if denom > 0 else math.nan
        noise_out[name] = float(np.sqrt(np.mean(ei**2)))
    return nrmse, noise_out


def _summarise(prob: _Problem, sol: _Solution, free_names, flagged, reasons, partners, fix_unidentifiable: bool,
               rcond: float, total_nfev: int, start_from: str, warnings: list[str], t0: float) -> IdentificationResult:
    """Statistics at the optimum and the result object."""
    model, res, idx, scales = prob.model, sol.res, sol.idx, sol.scales
    p = prob.p0.copy()
    p[idx] = sol.z_p * scales
    x0 = sol.z_x0 * prob.x_scale if prob.n_x0 else None
    r, J = sol.fn(res.x)
    ssr = float(r @ r)
    cov_z, _ = covariance(J, r.size - J.shape[1], ssr)
    P = len(idx)
    cov = cov_z[:P, :P] * np.outer(scales, scales)
    flagged_after, reasons_after = identifiability(J[:, :P], free_names, rcond)
    for nm in flagged_after:
        warnings.append(f"{nm} is not identifiable at the optimum: {reasons_after[nm]}")
    if any(nm in reasons and nm not in free_names for nm in flagged):
        # the reasons of the held parameters, re-evaluated at the estimate (the compensating changes depend on it)
        idx_r, scales_r, fn_r = prob.build(prob.requested, sol.Wt)
        _, J_r = fn_r(np.concatenate([p[idx_r] / scales_r, res.x[P:]]))
        update_reasons(reasons, partners, relative_columns(J_r[:, : len(idx_r)], p[idx_r], scales_r), prob.requested,
                       flagged, rcond)
    if not res.success:
        warnings.append(f"optimiser did not converge: {res.message}")
    sim = simulate_outputs(model, prob.u, prob.dt, p, x0)
    nrmse, noise_out = _fit_quality(prob, sim)
    std = np.sqrt(np.abs(np.diag(cov)))
    ests = estimates_of(model, prob.requested, free_names, p, prob.p0, std, warnings)
    conditional, combos = conditional_report(model, p, flagged, partners, free_names, cov, warnings)
    return IdentificationResult(
        domain="time", parameters=ests, free=tuple(free_names), covariance=cov, correlation=correlation(cov),
        nrmse=nrmse,
        unidentifiable=tuple(nm for nm in flagged if nm in prob.requested) if fix_unidentifiable else tuple(flagged),
        reasons=reasons, noise_std=noise_out, x0=x0, cost=float(res.cost), nfev=total_nfev, success=bool(res.success),
        message=f"{res.message} (output error started from the {start_from}"
                + (f"; outputs fitted at every {prob.every}th sample)" if prob.every > 1 else ")"),
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warnings), model=model, p=p, t=prob.record.t,
        measured=prob.y, simulated=sim, conditional=conditional, combinations=combos,
    )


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
        (M, D, K, W), (dM, dD, dK, dW) = derivatives(model, p, idx)
        r = ((qdd @ M.T + qd @ D.T + q @ K.T - uk @ W.T) * wrow).ravel()
        J = np.empty((r.size, len(idx)))
        for j in range(len(idx)):
            J[:, j] = ((qdd @ dM[j].T + qd @ dD[j].T + q @ dK[j].T - uk @ dW[j].T) * wrow).ravel() * scales[j]
        return r, J

    return starting_estimate(model, fn, p0[idx] / scales, names, scales, bounds, max_nfev)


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
    A, B, Cx = model.state_space(p)
    Ad, _ = zoh(A, B, dt)
    lam = np.linalg.eigvals(A) - 1.0 / tau
    poles = np.exp(lam * dt)
    poles = np.where(np.abs(poles.imag) < 1e-12, poles.real, poles)
    try:
        return place_poles(Ad.T, Cx.T, poles).gain_matrix.T
    except (ValueError, np.linalg.LinAlgError):
        return None
