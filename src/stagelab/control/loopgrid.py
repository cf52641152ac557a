"""The frequency grid on which a loop is analysed, chosen from the loop itself.

* Data: the data frequencies and ``DATA_SUBSAMPLES`` points of the
  interpolant inside every interval between them (the interpolant may cross a
  curve twice, or dip, between two samples).
* LTI systems: from the natural frequencies of the poles and zeros, two
  decades beyond the lowest and the highest, with a fine local grid across
  every lightly damped pole or zero (``|f/f_n - 1| <= 20 zeta``).
* Callables: the requested range (0.1-5000 Hz by default).

Continuous LTI and callable grids are then extended by decades at either end
until the magnitude is monotone over the outermost decade and moving away
from 1 (or flat), so that no crossover lies beyond the grid. A discrete loop
is always analysed up to its Nyquist frequency ``fs/2``. A grid that cannot be
closed this way is never cut silently: the end is reported, and a continuous
callable that does not settle above its range (e.g. a sampled loop passed
without ``fs``) is refused.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.control.loopdata import Response

__all__ = ["Grid", "analysis_grid"]

PPD = 2000  # default points per decade
PHASE_SETTLED_DEG = 1.0  # [deg] over the outermost decade of the low end
MAX_DECADES = 10  # extension limit at each end
NYQ_GAP = 1e-9  # a discrete grid ends at fs/2 (1 - NYQ_GAP)
DATA_SUBSAMPLES = 8  # interpolant points inside every interval of data (log-spaced)


@dataclass(frozen=True, eq=False)
class Grid:
    """Frequencies [Hz], the response on them and how the grid was closed.

    Attributes
    ----------
    f : ndarray
        Ascending frequencies [Hz].
    L : ndarray of complex
        Response at ``f`` (finite).
    unsettled : tuple of str
        Ends ("low", "high") where the magnitude had not settled.
    notes : tuple of str
        What was extended or dropped.
    """

    f: np.ndarray
    L: np.ndarray
    unsettled: tuple = ()
    notes: tuple = ()


def _settled(g: np.ndarray) -> bool:
    """``g = log|L|`` over the outermost decade, ordered outwards: monotone and moving away from 0."""
    if g.size < 3 or not np.all(np.isfinite(g)):
        return False
    d = np.diff(g)
    tol = 1e-9 * (1.0 + float(np.max(np.abs(g))))
    if not (np.all(d <= tol) or np.all(d >= -tol)):
        return False
    change = g[-1] - g[0]
    return abs(change) < 1e-6 or (np.sign(change) == np.sign(g[-1]) and g[-1] != 0.0)


def _phase_settled(L: np.ndarray) -> bool:
    """The unwrapped phase of ``L`` changes by less than ``PHASE_SETTLED_DEG`` over these points."""
    ph = np.unwrap(np.angle(L))
    return bool(np.ptp(ph) < math.radians(PHASE_SETTLED_DEG))


def _extend(resp, f, L, ppd, side, cap):
    """Extend ``(f, L)`` by decades at ``side`` until settled; returns f, L, settled, decades added."""
    added = 0
    while True:
        k = max(3, int(round(ppd)))
        seg = slice(0, k + 1) if side == "low" else slice(-(k + 1), None)
        g = np.log(np.abs(L[seg]))
        if side == "low":
            g = g[::-1]
        # at the low end the phase of a rational loop settles too (a delay adds nothing there): a phase
        # crossover below the grid would otherwise be missed where |L| is already monotone
        if _settled(g) and (side != "low" or _phase_settled(L[seg])):
            return f, L, True, added
        if added >= MAX_DECADES:
            return f, L, False, added
        if side == "low":
            fn = np.geomspace(f[0] / 10.0, f[0], k + 1)[:-1]
        else:
            top = f[-1] * 10.0 if cap is None else min(f[-1] * 10.0, cap)
            if top <= f[-1]:
                return f, L, True, added
            fn = np.geomspace(f[-1], top, k + 1)[1:]
        Ln = resp(fn)
        if not np.all(np.isfinite(Ln)) or np.any(Ln == 0):
            return f, L, False, added
        f, L = (np.r_[fn, f], np.r_[Ln, L]) if side == "low" else (np.r_[f, fn], np.r_[L, Ln])
        added += 1


def _local_points(resp: Response, lo: float, hi: float) -> np.ndarray:
    """Fine grids across lightly damped poles and zeros of an LTI response."""
    pts = []
    feats = np.unique(np.round(np.c_[resp.features_hz, np.abs(resp.dampings)], 12), axis=0)
    for fn, z in feats:
        if z < 0.3 and lo < fn < hi:
            w = max(20.0 * z, 1e-6)
            pts.append(fn * (1.0 + np.linspace(-w, w, 401)))
    if not pts:
        return np.zeros(0)
    p = np.concatenate(pts)
    return p[(p > lo) & (p < hi)]


def analysis_grid(resp: Response, f_min: float | None = None, f_max: float | None = None,
                  n: int | None = None) -> Grid:
    """Grid and response for the margins and the Nyquist count of ``resp``.

    Parameters
    ----------
    resp : Response
        The loop.
    f_min, f_max : float, optional
        Range [Hz]: for data, the part of the data used; otherwise the starting
        range, extended as described in the module docstring.
    n : int, optional
        Points of the starting range (log-spaced); sets the density of the
        extensions too. Default 2000 per decade.

    Returns
    -------
    Grid
    """
    for name, v in (("f_min", f_min), ("f_max", f_max)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise StageConfigError(f"expected a positive frequency [Hz], received {v!r}", key=name)
    if f_min is not None and f_max is not None and not f_min < f_max:
        raise StageConfigError(f"expected f_min < f_max, received {f_min!r}, {f_max!r}", key="f_min")
    if resp.kind == "data":
        return _data_grid(resp, f_min, f_max)
    nyq = None if resp.fs is None else 0.5 * resp.fs
    feats = resp.features_hz[resp.features_hz > 0]
    if nyq is not None:
        feats = feats[feats < nyq]
    lo = f_min if f_min is not None else (float(feats.min()) / 100.0 if feats.size else 0.1)
    hi = f_max if f_max is not None else (float(feats.max()) * 100.0 if feats.size else 5000.0)
    if nyq is not None:
        hi = nyq * (1.0 - NYQ_GAP)
        lo = min(lo, hi / 1e4)
    if n is not None:
        if int(n) < 16:
            raise StageConfigError(f"expected at least 16 grid points, received {n}", key="n")
        ppd = int(n) / math.log10(hi / lo)
        f = np.geomspace(lo, hi, int(n))
    else:
        ppd = PPD
        f = np.geomspace(lo, hi, int(PPD * math.log10(hi / lo)) + 2)
    extra = _local_points(resp, lo, hi)
    if extra.size:
        f = np.unique(np.r_[f, extra])
        f = f[np.r_[True, np.diff(np.log(f)) > 1e-10]]
    with np.errstate(all="ignore"):
        L = resp(f)
    notes = []
    bad = ~np.isfinite(L) | (L == 0)
    if np.any(bad):
        notes.append(f"response not finite or zero at {int(bad.sum())} grid point(s) (poles or zeros on the "
                     "frequency axis); those points are left out")
        f, L = f[~bad], L[~bad]
    if f.size < 16:
        raise StageConfigError(f"received a loop response finite and non-zero at only {f.size} grid points in "
                               f"{lo:g} .. {hi:g} Hz; expected at least 16", key="loop")
    unsettled = []
    f, L, ok, k = _extend(resp, f, L, ppd, "low", None)
    if k:
        notes.append(f"grid extended {k} decade(s) below {lo:g} Hz")
    if not ok:
        unsettled.append("low")
    if nyq is None:
        f, L, ok, k = _extend(resp, f, L, ppd, "high", None)
        if k:
            notes.append(f"grid extended {k} decade(s) above {hi:g} Hz")
        if not ok:
            if resp.kind == "callable":
                raise StageConfigError(
                    f"the loop magnitude has not settled (monotone, moving away from 1) up to {f[-1]:g} Hz; "
                    "a sampled loop needs fs=..., a loop known only in a band should be given as data (f_hz, L)",
                    key="loop",
                )
            unsettled.append("high")
    for end in unsettled:
        at = f[0] if end == "low" else f[-1]
        msg = f"the loop magnitude has not settled at the {end} end of the grid ({at:g} Hz); crossings beyond it are not found"
        notes.append(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return Grid(f, L, tuple(unsettled), tuple(notes))


def _data_grid(resp: Response, f_min, f_max) -> Grid:
    f = resp.data_f
    keep = np.ones(f.size, bool)
    if f_min is not None:
        keep &= f >= f_min * (1 - 1e-12)
    if f_max is not None:
        keep &= f <= f_max * (1 + 1e-12)
    f = f[keep]
    if f.size < 2:
        raise StageConfigError(f"expected at least 2 data points in {f_min!r} .. {f_max!r} Hz, received {f.size}",
                               key="f_min")
    # the interpolant between the samples too: two crossings, or a dip of |1 + L|, inside one interval
    # leave no trace in the samples themselves
    x = np.log(f)
    t = np.arange(1, DATA_SUBSAMPLES + 1) / (DATA_SUBSAMPLES + 1)
    fx = np.sort(np.r_[f, np.exp(x[:-1, None] + t[None, :] * np.diff(x)[:, None]).ravel()])
    return Grid(fx, resp(fx), (), ())
