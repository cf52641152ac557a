"""Modulus margin ``min |1 + L| = 1 / max|S|``: the local minima of ``|1 + L|`` on a loop's grid, refined.

Every local minimum of ``|1 + L|`` on the analysis grid is refined by a
golden-section search on the loop itself (or on the data interpolant), all
of them at once. A minimum of the grid that does not stand out of the
response's rounding noise (a flat ``|1 + L|`` of an all-pass loop, or of a
loop whose polynomials cancel) is left out, unless a grid sixteen times finer
around it shows a smooth minimum: a loop oscillating with a few grid points
per period (a long delay) has third differences as large as rounding noise,
but they shrink on the finer grid and the noise's do not. A minimum inside
the first or the last grid interval (a spline overshooting between the last
samples of coarse data) is refined there too; the values at the ends
themselves (``f = 0``, Nyquist, ``f -> inf``) are candidates of their own.
"""

from __future__ import annotations

import math

import numpy as np

from stagelab.control.loopdata import Response
from stagelab.control.loopgrid import Grid

__all__ = ["modulus_minima", "per_sample_minimum", "modulus_ends", "data_f"]

PROMINENCE = 1e-10  # least relative depth of a local minimum of |1 + L| [-]
_ROUNDING_MARGIN = 100.0  # ... and least depth in units of the response's rounding error [-]
_NOISE_WINDOW = 17  # grid points over which the rounding noise of |1 + L| is estimated
_FINE = 33  # points of the finer grid across the two grid intervals around a minimum (16 times finer)
_TTOL = 1e-12  # interval width in log f at which a minimum of |1 + L| is refined [-]
_MAX_STEPS = 200


def _third_difference_level(d: np.ndarray) -> np.ndarray:
    """Largest ``|third difference|`` of ``d`` over ``_NOISE_WINDOW`` samples, at each sample.

    Third differences of a smooth ``|1 + L|`` are ``~h^3`` times its third
    derivative, those of noise (white, or steps of the last digits) 1-4.5 times
    its level.
    """
    from scipy import ndimage  # scipy.ndimage loads scipy.signal's dependencies (~1 s): loaded when used
    d3 = ndimage.maximum_filter(np.abs(np.diff(d, 3)), size=_NOISE_WINDOW, mode="nearest")
    return np.r_[d3[:1], d3[:1], d3, d3[-1:]]


def _smooth_on_a_finer_grid(resp: Response, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Whether ``|1 + L|`` around each grid minimum ``idx`` is a smooth minimum on a grid sixteen times finer.

    On ``_FINE`` points across ``x[i-1] .. x[i+1]`` the depth of the minimum
    (below the lower of the two ends) must exceed the same multiple of the
    finer grid's third differences as on the grid itself: those of a smooth
    curve shrink 4096-fold, those of rounding noise keep their level.
    """
    if not idx.size:
        return np.zeros(0, bool)
    t = np.linspace(0.0, 1.0, _FINE)
    xf = x[idx - 1, None] + t[None, :] * (x[idx + 1] - x[idx - 1])[:, None]
    df = np.abs(1.0 + resp.at_log(xf))
    depth = np.minimum(df[:, 0], df[:, -1]) - df.min(axis=1)
    noise = np.abs(np.diff(df, 3, axis=1)).max(axis=1)
    inner = (df.argmin(axis=1) > 0) & (df.argmin(axis=1) < _FINE - 1)
    return inner & np.isfinite(depth) & (depth > _ROUNDING_MARGIN / math.sqrt(20.0) * noise)


def _above_noise(resp: Response, x: np.ndarray, L: np.ndarray, d: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The grid minima ``idx`` standing out of the rounding noise of ``|1 + L|`` (mask)."""
    from scipy import signal  # scipy.signal takes ~1.5 s to import: loaded when used
    prom = signal.peak_prominences(-d, idx)[0]
    floor = PROMINENCE * (1.0 + d[idx])
    if resp.rounding is not None:
        with np.errstate(all="ignore"):
            floor = np.fmax(floor, _ROUNDING_MARGIN * np.abs(L[idx]) * resp.rounding(np.exp(x[idx])))
    keep = prom > floor
    if resp.kind != "data" and d.size > 3:
        # rounding noise with no estimate of its own (a state-space loop near clustered poles), or a loop
        # oscillating with a few grid points per period: a finer grid tells them apart
        noisy = keep & ~(prom > _ROUNDING_MARGIN / math.sqrt(20.0) * _third_difference_level(d)[idx])
        keep[noisy] = _smooth_on_a_finer_grid(resp, x, idx[noisy])
    # a sharp resonance also has large third differences: a minimum lower than every one kept is never
    # dropped, so the filter cannot make the modulus margin optimistic
    lowest = d[idx][keep].min() if keep.any() else d[idx].min()
    return keep | (d[idx] <= lowest)


def modulus_minima(resp: Response, x: np.ndarray, L: np.ndarray):
    """Local minima of ``|1 + L|`` inside the grid ``x = log f`` (``f`` [Hz]), refined.

    Returns
    -------
    xs, vs : list of float
        ``log f`` and ``|1 + L|`` [-] of each minimum.
    d : ndarray
        ``|1 + L|`` on the grid.
    """
    from scipy import signal  # scipy.signal takes ~1.5 s to import: loaded when used
    d = np.abs(1.0 + L)
    idx, _ = signal.find_peaks(-d)
    if idx.size:
        idx = idx[_above_noise(resp, x, L, d, idx)]
    # in the offset t from the grid point: the search's tolerance is then absolute in t, not relative to
    # log f (a loop touching -1 would otherwise keep |1 + L| ~ 1e-8)
    x0 = x[idx]
    tm, vm = _minimise(lambda t, k: np.abs(1.0 + resp.at_log(x0[k] + t)), x[idx - 1] - x0, x[idx + 1] - x0)
    better = vm <= d[idx]
    xs = list(np.where(better, x0 + tm, x0))
    vs = list(np.where(better, vm, d[idx]))
    for x_end, v_end in _end_interval_minima(resp, x, d):
        xs.append(x_end)
        vs.append(v_end)
    order = np.argsort(xs, kind="stable")
    return [float(xs[k]) for k in order], [float(vs[k]) for k in order], d


def _end_interval_minima(resp: Response, x: np.ndarray, d: np.ndarray) -> list:
    """A minimum of ``|1 + L|`` inside the first or last grid interval where the end sample is the lower one."""
    if d.size < 2:
        return []
    ends = [(0, 1), (d.size - 1, d.size - 2)]
    ends = [(j, k) for j, k in ends if d[j] <= d[k]]
    if not ends:
        return []
    lo = np.array([min(x[j], x[k]) for j, k in ends])
    hi = np.array([max(x[j], x[k]) for j, k in ends])
    tm, vm = _minimise(lambda t, k: np.abs(1.0 + resp.at_log(t)), lo, hi)
    out = []
    for (j, _), t, v in zip(ends, tm, vm):
        if v < d[j] - PROMINENCE * (1.0 + d[j]) and abs(t - x[j]) > 10.0 * _TTOL:
            out.append((float(t), float(v)))
    return out


def data_f(resp: Response, f: np.ndarray) -> np.ndarray:
    """The data's frequencies inside the analysed range ``f[0] .. f[-1]`` [Hz]."""
    return resp.data_f[(resp.data_f >= f[0]) & (resp.data_f <= f[-1])]


def per_sample_minimum(resp: Response, f: np.ndarray, xm, vm):
    """Data: one minimum of ``|1 + L|`` per local minimum of the samples, the interpolant's lowest between its
    neighbouring samples (python-control's list, each found where the interpolant has it)."""
    from scipy import signal  # scipy.signal takes ~1.5 s to import: loaded when used
    fd = data_f(resp, f)
    d = np.abs(1.0 + resp(fd))
    idx, _ = signal.find_peaks(-d, prominence=PROMINENCE * (1.0 + float(d.min(initial=0.0))))
    xm, vm, xd = np.asarray(xm, float), np.asarray(vm, float), np.log(fd)
    out_x, out_v = [], []
    ends = [j for j in (0, d.size - 1) if d.size > 1 and d[j] <= d[1 if j == 0 else -2]]
    for j in sorted(set(idx.tolist()) | set(ends)):
        inside = np.nonzero((xm >= xd[max(j - 1, 0)]) & (xm <= xd[min(j + 1, d.size - 1)]))[0]
        k = inside[np.argmin(vm[inside])] if inside.size else None
        if k is not None and vm[k] <= d[j]:
            out_x.append(float(xm[k]))
            out_v.append(float(vm[k]))
        elif j not in ends:
            out_x.append(float(xd[j]))
            out_v.append(float(d[j]))
    # a dip of the interpolant between samples lower than every sample (a spline overshooting between
    # coarse samples) is listed too, so the modulus margin is never above what the interpolant reaches
    low = min(out_v + [float(d.min(initial=math.inf))])
    extra = [(float(a), float(b)) for a, b in zip(xm, vm) if b < low and float(a) not in out_x]
    if extra:
        pairs = sorted(list(zip(out_x, out_v)) + extra)
        out_x, out_v = [a for a, _ in pairs], [b for _, b in pairs]
    return out_x, out_v


def _minimise(fun, lo, hi):
    """Minima of ``fun(t, k)`` over ``lo[k] <= t <= hi[k]`` for every ``k`` at once: ``(t, value)`` arrays.

    Golden-section search to a width of ``_TTOL``; ``fun`` is called with the
    points of the intervals still open and their indices ``k``, about 55 times
    in all however many intervals there are.
    """
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    a, b = np.array(lo, dtype=float), np.array(hi, dtype=float)
    k = np.arange(a.size)
    c, e = b - r * (b - a), a + r * (b - a)
    fc, fe = fun(c, k), fun(e, k)
    for _ in range(_MAX_STEPS):
        k = np.nonzero(b - a > _TTOL)[0]
        if not k.size:
            break
        left = fc[k] < fe[k]  # the minimum lies in [a, e]: e <- c and a new c; else c <- e and a new e
        kl, kr = k[left], k[~left]
        b[kl], e[kl], fe[kl] = e[kl], c[kl], fc[kl]
        a[kr], c[kr], fc[kr] = c[kr], e[kr], fe[kr]
        c[kl] = b[kl] - r * (b[kl] - a[kl])
        e[kr] = a[kr] + r * (b[kr] - a[kr])
        new = np.where(left, c[k], e[k])
        fn = fun(new, k)
        fc[kl], fe[kr] = fn[left], fn[~left]
    pick = ~(fe < fc)
    return np.where(pick, c, e), np.where(pick, fc, fe)


def modulus_ends(resp: Response, grid: Grid, d: np.ndarray, dc: complex, top: complex) -> list:
    """Candidates for ``min |1 + L|`` at the ends: ``[(f_hz, value, on_edge)]``."""
    out = []
    if d[0] <= d[1]:
        if np.isfinite(dc):
            out.append((0.0, abs(1.0 + dc), False))
        else:
            out.append((float(grid.f[0]), float(d[0]), True))
    if d[-1] <= d[-2]:
        if resp.fs is not None and np.isfinite(top):
            out.append((0.5 * resp.fs, abs(1.0 + top), False))
        elif resp.kind == "lti" and np.isfinite(top):
            out.append((math.inf, abs(1.0 + top), True))
        else:
            out.append((float(grid.f[-1]), float(d[-1]), True))
    return out
