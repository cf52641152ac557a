"""Shared machinery of the fits: free parameters, scaling, bounds, weighting, the least-squares solver.

The fits move ``z = p / scale`` (parameters relative to their initial values,
or to a typical magnitude of their unit when that is zero) with scipy's
trust-region reflective least squares; residual and Jacobian are evaluated
together (:class:`EvalCache`), one simulation per point.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy import linalg, optimize

from stagelab import progress
from stagelab.errors import StageConfigError
from stagelab.sysid.model import GreyBoxModel

__all__ = [
    "START_FACTOR",
    "parameter_scales",
    "resolve_free",
    "parameter_bounds",
    "EvalCache",
    "least_squares",
    "starting_estimate",
    "initial_vector",
    "check_start",
    "with_values",
    "whitening",
    "plausible",
]

#: Typical magnitudes for scaling parameters whose initial value is zero (by SI unit).
_TYPICAL = {"m": 1e-3, "kg": 1.0, "kg*m**2": 0.1, "N/m": 1e4, "N*m/rad": 100.0, "N*s/m": 1.0, "N*m*s/rad": 1.0}

#: A starting stage may move no parameter beyond this factor of its initial value.
START_FACTOR = 2.0


def parameter_scales(model: GreyBoxModel, p0: np.ndarray, idx: Sequence[int]) -> np.ndarray:
    out = []
    for j in idx:
        v = abs(p0[j])
        out.append(v if v > 0 else _TYPICAL.get(model.unit(model.names[j]), 1.0))
    return np.array(out, dtype=float)


def resolve_free(model: GreyBoxModel, free: Iterable[str] | None) -> list[str]:
    """The names to estimate: ``free`` checked against the model, or its default candidates.

    Raises
    ------
    StageConfigError
        For an unknown or repeated name, or nothing to estimate.
    """
    if free is None:
        free = list(model.candidates)
    free = [f.strip() for f in free if f.strip()]
    for n in free:
        if n not in model.names:
            cand = list(model.candidates)
            other = [c for c in model.names if c not in cand]
            source = f" ({model.candidates_source})" if model.candidates_source else ""
            hint = (f"free any of {', '.join(cand)}{source}"
                    + (f" or {', '.join(other)}" if other else "")) if cand else f"the model has {', '.join(model.names)}"
            raise StageConfigError(f"unknown parameter {n!r}; {hint}", "free")
    if len(set(free)) != len(free):
        raise StageConfigError(f"free parameters repeat: {free}", "free")
    if not free:
        raise StageConfigError("no parameter to estimate; give at least one free parameter", "free")
    return free


def parameter_bounds(model: GreyBoxModel, names: Sequence[str], scales: np.ndarray, bounds: Mapping[str, tuple[float, float]] | None):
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


class EvalCache:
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
            progress.tick(kind="evaluation")

    def res(self, z):
        self._eval(z)
        return self.r

    def jac(self, z):
        self._eval(z)
        return self.J


def least_squares(cache: EvalCache, z0, lo, hi, max_nfev: int):
    z0 = np.clip(z0, np.where(np.isfinite(lo), lo + 1e-12, lo), np.where(np.isfinite(hi), hi - 1e-12, hi))
    return optimize.least_squares(
        cache.res, z0, jac=cache.jac, bounds=(lo, hi), method="trf", x_scale=1.0,
        ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=max_nfev,
    )


def starting_estimate(model: GreyBoxModel, fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], z0: np.ndarray,
                      names: Sequence[str], scales: np.ndarray, bounds, max_nfev: int) -> np.ndarray | None:
    """Minimise a starting stage's residual ``fn`` (equation error) from ``z0``; None if it fails or diverges."""
    lo, hi = parameter_bounds(model, names, scales, bounds)
    try:
        res = least_squares(EvalCache(fn), z0, lo, hi, max_nfev)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return res.x if np.all(np.isfinite(res.x)) else None


def initial_vector(model: GreyBoxModel, initial: Mapping[str, float] | np.ndarray | None,
                   bounds: Mapping[str, tuple[float, float]] | None = None) -> np.ndarray:
    """The start vector: ``initial`` (by name over the nominal values, or a full vector) checked by :func:`check_start`."""
    if initial is None:
        return model.nominal.copy()
    if isinstance(initial, np.ndarray):
        if initial.shape != model.nominal.shape:
            raise StageConfigError(f"initial vector has shape {initial.shape}, expected {model.nominal.shape}", "initial")
        p = initial.astype(float).copy()
        check_start(model, p, model.names, bounds)
        return p
    p = model.vector(initial)
    check_start(model, p, list(initial), bounds)
    return p


def check_start(model: GreyBoxModel, p: np.ndarray, names: Iterable[str],
                bounds: Mapping[str, tuple[float, float]] | None = None) -> None:
    """Refuse start values of ``names`` outside their admissible range, before any fit.

    The range is ``bounds[name]`` if given, else ``model.bounds[name]``;
    ``model.positive`` parameters must be above 0.

    Raises
    ------
    StageConfigError
        Keyed by the parameter name, with the value and the bound in its unit.
    """
    for name in names:
        v = float(p[model.index(name)])
        lo, hi = (bounds or {}).get(name) or model.bounds.get(name, (-math.inf, math.inf))
        strict = name in model.positive and lo <= 0.0
        lo = max(lo, 0.0) if name in model.positive else lo
        unit = model.unit(name)
        if not math.isfinite(v):
            raise StageConfigError(f"start value {name} = {v!r} {unit}: expected a finite number", name)
        if v < lo or (strict and v <= lo) or v > hi:
            if math.isinf(hi):
                want = f"{'>' if strict else '>='} {lo:g} {unit}"
            elif math.isinf(lo):
                want = f"<= {hi:g} {unit}"
            else:
                want = f"between {lo:g} and {hi:g} {unit}"
            raise StageConfigError(f"start value {name} = {v:.6g} {unit} is outside its bounds: expected {want}", name)


def with_values(p0: np.ndarray, idx: Sequence[int], values: np.ndarray) -> np.ndarray:
    p = p0.copy()
    p[list(idx)] = values
    return p


def whitening(noise, n: int) -> np.ndarray:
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


def plausible(z: np.ndarray, p_init: np.ndarray) -> bool:
    """Whether a starting-stage estimate stays within a factor of the initial values (z = p / |p_init|)."""
    if not np.all(np.isfinite(z)):
        return False
    ratio = np.abs(z[p_init != 0])
    sign_ok = np.all(np.sign(z[p_init != 0]) == np.sign(p_init[p_init != 0]))
    return bool(sign_ok and np.all(ratio <= START_FACTOR) and np.all(ratio >= 1.0 / START_FACTOR))
