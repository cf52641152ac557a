"""Identifiability from the Jacobian, parameter statistics and what the fit reports about them.

Parameters that do not (or only in combination) enter the outputs are
detected from the Jacobian -- zero columns and null directions of its
singular value decomposition -- not from their names. Standard errors come
from ``cov = s^2 (J^T J)^-1`` at the optimum (``s^2`` the residual variance);
estimates that the data determine only given a held parameter are reported as
conditional, with the identifiable combinations of the model.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from stagelab.errors import ModelError
from stagelab.sysid.model import GreyBoxModel
from stagelab.sysid.results import ParameterEstimate, format_value

__all__ = [
    "identifiability",
    "covariance",
    "correlation",
    "relative_columns",
    "update_reasons",
    "conditional_on",
    "held_combinations",
    "none_identifiable",
    "estimates_of",
    "sign_invariant",
    "conditional_report",
]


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


def covariance(J: np.ndarray, dof: int, ssr: float) -> tuple[np.ndarray, float]:
    """``s^2 (J^T J)^-1`` via the SVD, with ``s^2 = ssr / dof``."""
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    tol = s[0] * max(J.shape) * np.finfo(float).eps if s.size else 0.0
    inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0) ** 2, np.inf)
    s2 = ssr / max(dof, 1)
    cov = (vt.T * inv) @ vt if np.all(np.isfinite(inv)) else np.full((J.shape[1], J.shape[1]), np.inf)
    return cov * s2, s2


def correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = cov / np.outer(d, d)
    return np.clip(np.nan_to_num(out), -1.0, 1.0)


def relative_columns(J: np.ndarray, values: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Jacobian columns per relative change of the *current* values (the fit's z are relative to the initial ones)."""
    f = np.where(values != 0, np.abs(values) / scales, 1.0)
    return J * f


def update_reasons(reasons: dict[str, str], partners: dict[str, tuple[str, ...]], J: np.ndarray,
                    names: Sequence[str], flagged: Sequence[str], rcond: float) -> None:
    """Replace the reasons of ``flagged`` by those at the estimate (same flags; the percentages move with it)."""
    new_partners: dict[str, tuple[str, ...]] = {}
    again, why = identifiability(J, names, rcond, new_partners)
    for nm in flagged:
        if nm in again and nm in why:
            reasons[nm] = why[nm] + " (at the estimate)"
            if nm in new_partners:
                partners[nm] = new_partners[nm]


def conditional_on(flagged: Sequence[str], partners: Mapping[str, tuple[str, ...]], free_names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """``{estimated parameter: held parameters it shares a null direction with}``."""
    out: dict[str, list[str]] = {}
    for held in flagged:
        for q in partners.get(held, ()):
            if q in free_names and held not in free_names:
                out.setdefault(q, []).append(held)
    return {k: tuple(v) for k, v in out.items()}


def held_combinations(model: GreyBoxModel, p: np.ndarray, free_names: Sequence[str], cov: np.ndarray,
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


def none_identifiable(requested: Sequence[str], reasons: Mapping[str, str]) -> ModelError:
    why = "; ".join(f"{n} {reasons.get(n, '')}" for n in requested)
    if all("zero Jacobian column" in reasons.get(n, "") for n in requested) and len(requested) > 1:
        why = ("no free parameter changes the simulated outputs (zero Jacobian columns): "
               "do the inputs excite the platform, are they all zero?")
    return ModelError(f"nothing to estimate: none of {', '.join(requested)} can be determined from these data: {why}")


def estimates_of(model, requested, free_names, p, p0, std, warnings) -> tuple[ParameterEstimate, ...]:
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


def sign_invariant(model: GreyBoxModel, p: np.ndarray, j: int) -> bool:
    """Whether M, D, K, W (and so every output) are unchanged by p_j -> -p_j."""
    q = p.copy()
    q[j] = -q[j]
    for a, b in zip(model.matrices(p), model.matrices(q)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if not np.allclose(a, b, rtol=1e-12, atol=1e-14 * max(np.abs(a).max(), 1e-300)):
            return False
    return True


def conditional_report(model, p, flagged, partners, free_names, cov, warnings):
    """Conditional estimates and identifiable combinations, with a warning that says what they mean."""
    held = [n for n in flagged if n not in free_names]
    for n in free_names:  # a parameter that enters only squared (y_g: m_p y_g^2): its sign is not in the data
        j = model.index(n)
        if p[j] != 0 and sign_invariant(model, p, j):
            warnings.append(f"the sign of {n} is not determined by the data: the model is unchanged by {n} -> -{n} "
                            f"(the estimate {p[j]:.6g} {model.unit(n)} takes the sign of the initial value)")
    conditional = conditional_on(held, partners, free_names)
    combos = held_combinations(model, p, free_names, cov, held)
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
            msg += "; the data fix " + ", ".join(f"{k} = {format_value(combos[k]['value'], combos[k]['std'])} +- "
                                                 f"{combos[k]['std']:.2g} {combos[k]['unit']}" for k in mine)
        warnings.append(msg)
    return conditional, combos
