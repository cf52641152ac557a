"""Grey-box fit to frequency-response data (e.g. [Pechgraber2025] Section 5.3, Fig. 8).

The model response is ``G(jw) = C (K + jw D - w^2 M)^-1 W`` (continuous) or,
for sampled data (``FRD.dt``), the ZOH-discrete ``G(z) = C (zI - Ad)^-1 Bd``,
with analytic parameter sensitivities; the fit reads the full FRF or some
channels of it through fixed input/output transforms (``FRD.output_transform``,
``FRD.input_transform``, ``FRD.mask``).
"""

from __future__ import annotations

import math
import time
from typing import Iterable, Mapping

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.linear.discretize import zoh_sensitivities
from stagelab.linear.frd import FRD
from stagelab.linear.state_space import second_order_sensitivities
from stagelab.sysid.identifiability import (conditional_report, correlation, covariance, estimates_of, identifiability,
                                            none_identifiable, relative_columns, update_reasons)
from stagelab.sysid.leastsq import (EvalCache, initial_vector, least_squares, parameter_bounds, parameter_scales,
                                    resolve_free, starting_estimate, with_values)
from stagelab.sysid.model import GreyBoxModel, derivatives
from stagelab.sysid.results import IdentificationResult
from stagelab.sysid.threads import single_threaded

__all__ = ["frequency_response", "fit_frequency_domain"]


def frequency_response(
    model: GreyBoxModel, freqs_hz: np.ndarray, values: Mapping[str, float] | np.ndarray | None = None, dt: float | None = None
) -> np.ndarray:
    """Model FRF ``C (K + jw D - w^2 M)^-1 W`` (or the ZOH-discrete one if ``dt``), shape (F, n_out, n_in)."""
    p = values if isinstance(values, np.ndarray) else model.vector(values)
    G, _ = _frf_sens(model, p, [], np.asarray(freqs_hz, dtype=float), dt)
    return G


def _frf_sens(model: GreyBoxModel, p, idx, f, dt):
    w = 2 * math.pi * f
    mats, dmats = derivatives(model, p, idx)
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
        p = with_values(p0, idx, z * scales)
        mats, dmats = derivatives(model, p, idx)
        r = resid(*mats)
        J = np.empty((r.size, len(idx)))
        for j, dm in enumerate(zip(*dmats)):
            dM, dD, dK, dW = dm
            H = dK[None] + 1j * w[:, None, None] * dD[None] - (w**2)[:, None, None] * dM[None]
            E = (H @ G - dW[None]) * wrow
            J[:, j] = np.concatenate([E.real.ravel(), E.imag.ravel()]) * scales[j]
        return r, J

    return starting_estimate(model, fn, p0[idx] / scales, names, scales, bounds, max_nfev)


def _frd_whitening(cov: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per frequency, ``L^-1`` of the real covariance of ``[Re e; Im e]`` (circular complex errors e)."""
    C = cov[:, keep][:, :, keep]
    R = 0.5 * np.block([[C.real, -C.imag], [C.imag, C.real]])
    R = 0.5 * (R + np.swapaxes(R, 1, 2))
    k2 = R.shape[1]
    R = R + np.eye(k2)[None] * (1e-12 * np.max(np.abs(np.diagonal(R, axis1=1, axis2=2)), axis=1))[:, None, None]
    L = np.linalg.cholesky(R)
    return np.linalg.inv(L)


@single_threaded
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
    """Grey-box fit to frequency-response data (e.g. [Pechgraber2025] Section 5.3, Fig. 8).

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
    requested = resolve_free(model, free)
    p0 = initial_vector(model, initial, bounds)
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
    build = _residual_builder(model, frd, p0, Tout, Tin, mask, 1.0 / sigma[:, mask])

    warnings: list[str] = []
    idx, scales, fn = build(requested)
    _, J0 = fn(p0[idx] / scales)
    partners: dict[str, tuple[str, ...]] = {}
    flagged, reasons = identifiability(J0, requested, rcond, partners)
    free_names = [nm for nm in requested if not (fix_unidentifiable and nm in flagged)]
    if not free_names:
        raise none_identifiable(requested, reasons)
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
    cache = EvalCache(fn)
    lo, hi = parameter_bounds(model, free_names, scales, bounds)
    res = least_squares(cache, z0, lo, hi, max_nfev)
    p = p0.copy()
    p[idx] = res.x * scales
    r, J = fn(res.x)
    ssr = float(r @ r)
    cov_z, _ = covariance(J, r.size - J.shape[1], ssr)
    cov = _weighting_covariance(frd, cov_z * np.outer(scales, scales), shape, warnings)
    flagged_after, reasons_after = identifiability(J, free_names, rcond)
    for nm in flagged_after:
        warnings.append(f"{nm} is not identifiable at the optimum: {reasons_after[nm]}")
    if any(nm not in free_names for nm in flagged):
        idx_r, scales_r, fn_r = build(requested)
        _, J_r = fn_r(p[idx_r] / scales_r)
        update_reasons(reasons, partners, relative_columns(J_r, p[idx_r], scales_r), requested, flagged, rcond)
    if not res.success:
        warnings.append(f"optimiser did not converge: {res.message}")
    nrmse = _channel_nrmse(Tout @ frequency_response(model, f, p, frd.dt) @ Tin, frd.G, mask)
    std = np.sqrt(np.abs(np.diag(cov)))
    ests = estimates_of(model, requested, free_names, p, p0, std, warnings)
    conditional, combos = conditional_report(model, p, flagged, partners, free_names, cov, warnings)
    return IdentificationResult(
        domain="freq", parameters=ests, free=tuple(free_names), covariance=cov, correlation=correlation(cov),
        nrmse=nrmse, unidentifiable=tuple(flagged), reasons=reasons, noise_std={}, x0=None, cost=float(res.cost),
        nfev=cache.count, success=bool(res.success), message=f"{res.message} (output error started from the {start_from})",
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warnings), model=model, p=p, frd=frd,
        conditional=conditional, combinations=combos,
    )


def _residual_builder(model: GreyBoxModel, frd: FRD, p0: np.ndarray, Tout, Tin, mask, wgt):
    """``build(names) -> (idx, scales, fn)``: the weighted FRF error of the free ``names`` and its Jacobian."""
    f = frd.freqs_hz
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
        scales = parameter_scales(model, p0, idx)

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

    return build


def _weighting_covariance(frd: FRD, cov: np.ndarray, shape: tuple[int, int], warnings: list[str]) -> np.ndarray:
    """The parameter covariance corrected for sample-variance weights, with warnings on how far to trust it."""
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
    return cov


def _channel_nrmse(Gm: np.ndarray, G: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """``||G_model - G_meas|| / ||G_meas||`` of each fitted channel ``Gij``."""
    nrmse = {}
    for i in range(mask.shape[0]):
        for j in range(mask.shape[1]):
            if mask[i, j]:
                nrmse[f"G{i + 1}{j + 1}"] = float(np.linalg.norm(Gm[:, i, j] - G[:, i, j]) / np.linalg.norm(G[:, i, j]))
    return nrmse
