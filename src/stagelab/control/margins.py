"""Loop margins: every crossing, refined on the loop itself or on the data interpolant.

Parametric margins (roots of polynomials built from a 30th-order loop) are
numerically fragile, so every margin here is computed from the loop's
frequency response on a grid chosen from the loop
(:func:`stagelab.control.loopgrid.analysis_grid`) and then refined on the exact
response, or for data on the interpolant
(:class:`stagelab.control.loopdata.FrdInterpolant`, the one the tuner uses):

* gain crossovers ``|L| = 1``: sign changes and exact zeros of ``log|L|``,
  refined with Brent's method;
* phase crossovers ``arg L = -180 deg (mod 360)``: sign changes and exact
  zeros of ``arg(-L)`` where ``Re L < 0``, refined with Brent's method; and the
  ends of the axis, where the response is real: ``f = 0`` when ``L(0)`` is finite
  and negative (a negative DC loop gain), Nyquist ``fs/2`` of a discrete loop,
  ``f -> inf`` of a continuous system with a negative feedthrough;
* modulus margin ``1 / max|S| = min |1 + L|``: every local minimum on the grid
  refined with a bounded scalar minimisation, plus the values at the ends.

The reported gain margin follows python-control's ``stability_margins``: of
all phase crossovers, the one whose margin is closest to 0 dB (a negative
value in dB is a *lower* gain margin, the factor by which the gain may drop);
the phase margin is the one of smallest magnitude. Margins say nothing about
closed-loop stability on their own; check it with the closed-loop poles or
:func:`nyquist_count`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.control.loopdata import UNRELIABLE, Response, frd_arrays, read_response
from stagelab.control.loopgrid import Grid, analysis_grid
from stagelab.control.modulus import data_f, modulus_ends, modulus_minima, per_sample_minimum

__all__ = ["LoopMargins", "loop_margins", "frequency_grid", "NyquistCount", "nyquist_count", "margins_of"]

_ZERO_LOG = 1e-12  # |log|L|| below this is a gain crossing sample [-]
_ZERO_ARG = 1e-12  # |arg(-L)| below this is a phase crossing sample [rad]
_WIDE_ARG = 1e-6  # |arg(-L)| at a refined crossing bracketed by a jump of pi or more [rad]
_FLAT = 1e-8  # |log|L|| or |arg(-L)| [-, rad] below this over a stretch: the loop lies on the curve
_FLAT_SAMPLES = 3  # ... over at least this many samples
_SUBSAMPLES = np.array([1e-4, 1e-2, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0 - 1e-4])  # next to a sample on a curve [-]
_REAL_TOL = 1e-9  # |Im L| <= tol |L| at f = 0 / Nyquist: real
_END_AGREEMENT = 0.25  # |L(grid end) / L(end) - 1| beyond this: L(end) is not where the loop tends [-]
_ZERO_END = 1e3  # |L(end)| within this many eps of max|L| on the grid ...
_TENDS_TO_ZERO = 1e-6  # ... and this far below max|L| over the decade next to the end: a zero rounded [-]
_AT_NYQUIST = 1e-3  # a root within this of fs/2 (relative) and of zeta = 0: a root at z = -1 [-]
_XTOL = 1e-14  # bracket width in log f at which a crossing is refined [-]
_MAX_BISECTIONS = 200


def frequency_grid(f_min: float, f_max: float, n: int) -> np.ndarray:
    """Logarithmic grid [Hz] of ``n`` points from ``f_min`` to ``f_max``."""
    if not (0 < f_min < f_max):
        raise StageConfigError(f"expected 0 < f_min < f_max, received {f_min!r}, {f_max!r}", key="f_min")
    if n < 16:
        raise StageConfigError(f"expected at least 16 grid points, received {n}", key="n")
    return np.geomspace(f_min, f_max, int(n))


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a SISO loop ``L`` and how they were found.

    Attributes
    ----------
    crossover_hz : float
        Gain crossover [Hz] at which the phase margin is taken (NaN if none).
    phase_margin_deg : float
        Phase margin [deg] (smallest in magnitude over all crossovers; inf if none).
    gain_margin_db : float
        Gain margin [dB] closest to 0 dB over all phase crossovers (inf if
        none); negative = lower gain margin.
    gain_margin_hz : float
        Phase crossover of that gain margin [Hz] (0 for a negative DC gain).
    modulus_margin : float
        ``1 / max|S| = min |1 + L|`` over the analysed range and its ends [-].
    peak_sensitivity_hz : float
        Frequency of ``max|S|`` [Hz] (``inf`` for the limit ``f -> inf``).
    crossovers_hz, phase_margins_deg : tuple of float
        All gain crossovers [Hz] and their phase margins [deg].
    phase_crossovers_hz, gain_margins_db : tuple of float
        All phase crossovers [Hz] and their gain margins [dB].
    modulus_margins, modulus_margins_hz : tuple of float
        Every local minimum of ``|1 + L|`` at ``0 < f < fs/2`` (or ``inf``) [-]
        and its frequency [Hz]; ``modulus_margin`` is also ``min`` over the
        ends, which these leave out.
    crossover_intervals_hz, phase_crossover_intervals_hz : tuple of (float, float)
        Stretches [Hz] over which the loop lies on ``|L| = 1`` or on the
        negative real axis (within ``1e-8`` in ``log|L|`` / ``arg(-L)`` [rad],
        e.g. a Tustin double integrator, real and negative up to Nyquist). Each
        is one entry of the lists above (the point of it with the smallest
        phase margin / the gain margin closest to 0 dB), not the sign changes
        of its rounding noise.
    source : str
        "lti", "callable" or "data".
    interpolation : str
        How data were interpolated ("" when the loop was evaluated exactly).
    f_range_hz : tuple of float
        First and last analysed frequency [Hz].
    n_points : int
        Grid points (data: the data points used; the interpolant is also read between them).
    edge_hits : tuple of str
        What lies on an end of the grid or data, where the truth may lie
        beyond: "modulus_margin", "gain_crossover", "phase_crossover",
        "low_end_unsettled", "high_end_unsettled".
    notes : tuple of str
        How the grid was made (extensions, dropped points).
    """

    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    gain_margin_hz: float
    modulus_margin: float
    peak_sensitivity_hz: float
    crossovers_hz: tuple
    phase_margins_deg: tuple
    phase_crossovers_hz: tuple
    gain_margins_db: tuple
    modulus_margins: tuple = ()
    modulus_margins_hz: tuple = ()
    crossover_intervals_hz: tuple = ()
    phase_crossover_intervals_hz: tuple = ()
    source: str = ""
    interpolation: str = ""
    f_range_hz: tuple = ()
    n_points: int = 0
    edge_hits: tuple = ()
    notes: tuple = ()

    @property
    def peak_sensitivity_db(self) -> float:
        """``max|S|`` [dB]."""
        return -20.0 * math.log10(self.modulus_margin)

    @property
    def upper_gain_margin_db(self) -> float:
        """Smallest positive gain margin [dB] (inf if none)."""
        pos = [g for g in self.gain_margins_db if g > 0]
        return min(pos) if pos else math.inf

    def summary(self) -> dict:
        """The four headline numbers (JSON-friendly; inf -> None)."""
        out = {
            "crossover_hz": self.crossover_hz,
            "phase_margin_deg": self.phase_margin_deg,
            "gain_margin_db": self.gain_margin_db,
            "modulus_margin": self.modulus_margin,
        }
        return {k: (None if not math.isfinite(v) else float(v)) for k, v in out.items()}

    def as_dict(self) -> dict:
        """All fields as plain Python types."""
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


# ------------------------------------------------------------ crossings
def _sample_signs(y: np.ndarray, tol: float) -> np.ndarray:
    return np.where(np.abs(y) <= tol, 0.0, np.sign(y))


def _runs(mask: np.ndarray) -> list:
    """``(first, last)`` index pairs of the runs of True in ``mask``."""
    z = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.nonzero(z == 1)[0], np.nonzero(z == -1)[0] - 1))


def _flat_runs(resp, x, y, y_of) -> list:
    """Runs of at least ``_FLAT_SAMPLES`` samples where ``|y| <= _FLAT``, between them too (the loop lies on the curve).

    ``y`` is also read between the samples, on the loop or the interpolant: a
    run whose samples lie on the curve but whose interpolant leaves it between
    two of them is split there.
    """
    out = []
    for a, b in _runs(np.abs(y) <= _FLAT):
        if b - a + 1 < _FLAT_SAMPLES:
            continue
        xm = 0.5 * (x[a:b] + x[a + 1:b + 1])
        with np.errstate(all="ignore"):
            ym = y_of(resp(np.exp(xm)))
        cut = np.nonzero(~(np.abs(ym) <= _FLAT))[0] + a  # interval (i, i + 1) leaves the curve
        for lo, hi in zip(np.r_[a, cut + 1], np.r_[cut, b]):
            if hi - lo + 1 >= _FLAT_SAMPLES:
                out.append((int(lo), int(hi)))
    return out


def _with_samples_near_zeros(resp, x, L, zero):
    """``x, L`` with the interpolant sampled inside every interval next to a sample lying on the curve.

    The sign of ``y`` on either side of such a sample then tells a crossing
    from a touch, and a second crossing close to it is bracketed.
    """
    iv = np.nonzero(zero[:-1] | zero[1:])[0]
    if not iv.size:
        return x, L
    xs = (x[iv, None] + _SUBSAMPLES[None, :] * (x[iv + 1] - x[iv])[:, None]).ravel()
    with np.errstate(all="ignore"):
        Ls = resp(np.exp(xs))
    ok = np.isfinite(Ls) & (Ls != 0)
    xa, La = np.r_[x, xs[ok]], np.r_[L, Ls[ok]]
    order = np.argsort(xa, kind="stable")
    return xa[order], La[order]


def _crossing_events(resp, x, L, y_of, tol):
    """Where ``y = y_of(L)`` crosses or touches zero.

    Returns the grid ``x, L, y`` (with interpolant samples added next to samples
    lying on the curve) and the events on it, in grid order: ``("bracket", i)``,
    a sign change between samples ``i, i+1``; ``("exact", i)``, a sample within
    ``tol`` of zero with samples off the curve on both sides (a crossing, a touch,
    or an end of the grid); ``("stretch", a, b)``, samples ``a..b`` and the curve
    between them within ``_FLAT`` of zero, or neighbouring samples within ``tol``:
    the loop lies on the curve there, one event however its rounding noise changes sign.
    """
    y = y_of(L)
    flat = _flat_runs(resp, x, y, y_of)
    inside = np.zeros(x.size, bool)
    for a, b in flat:
        inside[a:b + 1] = True
    zero = (np.abs(y) <= tol) & ~inside
    lo_hi = [(x[a], x[b]) for a, b in flat]
    x, L = _with_samples_near_zeros(resp, x, L, zero)
    y = y_of(L)
    inside = np.zeros(x.size, bool)
    stretches = []
    for xa, xb in lo_hi:
        a, b = int(np.searchsorted(x, xa)), int(np.searchsorted(x, xb))
        inside[a:b + 1] = True
        stretches.append((a, b))
    s = _sample_signs(y, tol)
    stretches = [(a, b) for a, b in stretches if _reaches_zero(s[max(a - 1, 0):b + 2])]
    inside[:] = False
    for a, b in stretches:
        inside[a:b + 1] = True
    for a, b in _runs((s == 0) & ~inside):
        if b > a:  # neighbouring samples (or a sample and the curve next to it) on the curve
            inside[a:b + 1] = True
            stretches.append((int(a), int(b)))
    s[inside] = 0.0
    events = [("bracket", int(i)) for i in np.nonzero(s[:-1] * s[1:] < 0)[0]]
    events += [("exact", int(i)) for i in np.nonzero((s == 0) & ~inside)[0]]
    events += [("stretch", a, b) for a, b in stretches]
    return x, L, y, sorted(events, key=lambda e: e[1])


def _reaches_zero(s: np.ndarray) -> bool:
    """A stretch (with its neighbours) holds a sample on the curve or a sign change: not a near miss or an asymptote."""
    nz = s[s != 0]
    return bool(nz.size < s.size or np.any(nz[:-1] * nz[1:] < 0))


def _refine(h, x0, x1, y0, y1) -> np.ndarray:
    """Zeros of ``h`` (``x -> y``, arrays) in the brackets ``[x0, x1]`` over which ``y0, y1`` change sign, all at once.

    Bisection to ``_XTOL`` (``h`` is evaluated on every open bracket together,
    about 40 times however many brackets there are: a loop with thousands of
    crossings takes no longer than one with a few), then the secant through the
    last bracket. A jump of ``h`` (the wrap of ``arg(-L)``) is converged to like a zero.
    """
    a, b = np.array(x0, dtype=float, ndmin=1), np.array(x1, dtype=float, ndmin=1)
    ya, yb = np.array(y0, dtype=float, ndmin=1), np.array(y1, dtype=float, ndmin=1)
    for _ in range(_MAX_BISECTIONS):
        live = np.nonzero(np.abs(b - a) > _XTOL + 4.0 * np.finfo(float).eps * np.abs(a))[0]
        if not live.size:
            break
        m = 0.5 * (a[live] + b[live])
        with np.errstate(all="ignore"):
            ym = np.asarray(h(m), dtype=float)
        left = np.sign(ym) == np.sign(ya[live])
        hit = ym == 0.0
        a[live] = np.where(left | hit, m, a[live])
        ya[live] = np.where(left, ym, np.where(hit, 0.0, ya[live]))
        b[live] = np.where(~left | hit, m, b[live])
        yb[live] = np.where(~left & ~hit, ym, np.where(hit, 0.0, yb[live]))
    with np.errstate(all="ignore"):
        t = np.where(np.isfinite(ya) & np.isfinite(yb) & (yb != ya), ya / (ya - yb), 0.5)
    return a + np.clip(t, 0.0, 1.0) * (b - a)


def _log_mag(L):
    with np.errstate(divide="ignore"):
        return np.log(np.abs(L))


def _neg_arg(L):
    return np.angle(-L)


def _gain_crossings(resp, x, L):
    """Gain crossovers: ``x`` of each, whether one is on an end, and the intervals where ``|L| = 1`` throughout."""
    x, L, g, events = _crossing_events(resp, x, L, _log_mag, _ZERO_LOG)
    br = np.array([e[1] for e in events if e[0] == "bracket"], dtype=int)
    refined = iter(_refine(lambda t: _log_mag(resp.at_log(t)), x[br], x[br + 1], g[br], g[br + 1]))
    xs, intervals, edge = [], [], False
    for e in events:
        if e[0] == "bracket":
            xs.append(next(refined))
            continue
        a, b = e[1], e[-1]
        edge |= a == 0 or b == x.size - 1
        if e[0] == "stretch":  # |L| = 1 throughout: the phase margin is the smallest on it
            intervals.append((a, b))
            a += int(np.argmin(np.abs(_neg_arg(L[a:b + 1]))))
        xs.append(x[a])
    return np.array(xs), edge, tuple((float(math.exp(x[a])), float(math.exp(x[b]))) for a, b in intervals)


def _axis_point(resp, x, L, a, b):
    """Where on a stretch of the negative real axis ``|L|`` is closest to 1 (``L = -1`` where it passes it)."""
    g = _log_mag(L[a:b + 1])
    k = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
    if k.size:
        i = a + int(k[0])
        return float(_refine(lambda t: _log_mag(resp.at_log(t)), x[i], x[i + 1], g[k[0]], g[k[0] + 1])[0])
    return x[a + int(np.argmin(np.abs(g)))]


def _phase_crossings(resp, x, L):
    """Phase crossovers: ``x`` and ``L`` of each, whether one is on an end, and the stretches on the axis."""
    x, L, a, events = _crossing_events(resp, x, L, _neg_arg, _ZERO_ARG)
    # a sign change of arg(-L) by less than pi with Re L < 0 on a side is a crossing of the negative real
    # axis; one by pi or more is usually the wrap on the positive axis, but on coarse data it may be either:
    # it counts when the refined point is a zero of arg(-L) (the wrap is a jump, which Brent's method stops at)
    wide = np.abs(a[:-1] - a[1:]) >= math.pi
    near = ~wide & ((L.real[:-1] < 0) | (L.real[1:] < 0))
    br = np.array([e[1] for e in events if e[0] == "bracket" and (near[e[1]] or wide[e[1]])], dtype=int)
    xb = _refine(lambda t: _neg_arg(resp.at_log(t)), x[br], x[br + 1], a[br], a[br + 1])
    refined = dict(zip(br.tolist(), zip(xb, resp.at_log(xb))))
    xs, Ls, intervals, edge = [], [], [], False
    for e in events:
        i = e[1]
        if e[0] == "bracket":
            if i not in refined:
                continue
            xi, Li = refined[i]
            if wide[i] and not abs(np.angle(-Li)) < _WIDE_ARG:
                continue
        else:
            b = e[-1]
            edge |= i == 0 or b == x.size - 1
            xi = x[i]
            if e[0] == "stretch":  # on the axis throughout: the gain margin closest to 0 dB on it
                xi = _axis_point(resp, x, L, i, b)
                if L.real[i] < 0:
                    intervals.append((float(math.exp(x[i])), float(math.exp(x[b]))))
            Li = complex(resp.at_log(np.array([xi]))[0]) if e[0] == "stretch" else complex(L[i])
        if Li.real < 0:
            xs.append(xi)
            Ls.append(Li)
    return np.array(xs), np.array(Ls, dtype=complex), edge, tuple(intervals)


def _real_negative(v: complex) -> bool:
    return bool(np.isfinite(v) and v.real < 0 and abs(v.imag) <= _REAL_TOL * abs(v))


def _join_ends(intervals: tuple, ends: list, f: np.ndarray):
    """A stretch on the negative real axis reaching an end of the grid takes in the end crossing beyond it."""
    out = []
    for lo, hi in intervals:
        for fe, Le in list(ends):
            if math.isclose(lo if fe == 0.0 else hi, f[0] if fe == 0.0 else f[-1], rel_tol=1e-12):
                ends.remove((fe, Le))
                lo, hi = (0.0, hi) if fe == 0.0 else (lo, fe)
        out.append((lo, hi))
    return tuple(out), ends


def _reached_ends(resp: Response, grid: Grid, bounds: dict) -> tuple[complex, complex]:
    """``L(0)`` and ``L(fs/2)`` (``L(inf)`` when continuous) where the loop on the grid tends to them, NaN elsewhere.

    An exact loop evaluated at an end may return a pole or a zero there rounded
    to a finite number (a discrete integrator's ``L(z = 1)`` as -4e13, a double
    zero at ``z = -1`` as 1e-16 of either sign); the grid sample next to the end
    then differs from it by more than ``_END_AGREEMENT``, and the value is not
    taken. Data keep their samples at ``f = 0`` and Nyquist, a continuous
    system its exact feedthrough ``D``. An end value at the rounding level of
    the loop (``|L|`` under ``bounds`` of :func:`_zero_bounds`: a zero at ``s = 0`` /
    ``z = 1``, ``z = -1`` or ``s -> inf``) is 0, never a phase crossover,
    whatever sign its rounding error has.
    """
    out = []
    for side, end, near in (("low", resp.dc, grid.L[0]), ("high", resp.top, grid.L[-1])):
        with np.errstate(all="ignore"):
            if np.isfinite(end) and abs(end) <= bounds[side]:
                end = complex(0.0)
            elif resp.kind != "data" and (side == "low" or resp.fs is not None):
                end = end if np.isfinite(end) and abs(near / end - 1.0) <= _END_AGREEMENT else math.nan
        out.append(complex(end))
    return out[0], out[1]


def _zero_bounds(resp: Response, grid: Grid) -> dict[str, float]:
    """The bound under which the loop at an end ("low" or "high") of the axis is a zero of the loop rounded.

    ``{end: min(floor, tends)}``, from the grid once per analysis: a value ``v``
    is a rounded zero when ``|v|`` is within
    ``_ZERO_END`` eps of ``max|L|`` on the grid (``floor``: a double zero at
    ``z = -1`` of a Tustin loop, evaluated from coefficients that carry
    rounding errors of their own, comes out as 1e-16 of either sign) and the
    loop does tend to zero there: ``|v|`` is below ``tends``, ``_TENDS_TO_ZERO``
    times ``max|L|`` over the decade of the grid next to that end, or no bound
    (infinite) when the loop has a root at ``z = -1`` (within ``_AT_NYQUIST``
    in frequency and damping; a multiple zero evaluated from a state-space
    realisation has a rounding floor far above its true values).
    """
    f, mag = grid.f, np.abs(grid.L)
    floor = _ZERO_END * np.finfo(float).eps * float(np.max(mag, initial=0.0))
    at_nyquist = resp.fs is not None and resp.features_hz.size and bool(np.any(
        (np.abs(resp.features_hz / (0.5 * resp.fs) - 1.0) <= _AT_NYQUIST) & (np.abs(resp.dampings) <= _AT_NYQUIST)))
    low = _TENDS_TO_ZERO * float(np.max(mag[f <= 10.0 * f[0]], initial=0.0))
    high = math.inf if at_nyquist else _TENDS_TO_ZERO * float(np.max(mag[f >= 0.1 * f[-1]], initial=0.0))
    return {"low": min(floor, low), "high": min(floor, high)}


def _off_rounded_end_zeros(resp: Response, grid: Grid, bounds: dict, xp: np.ndarray, Lp: np.ndarray):
    """Phase crossovers ``x = log f, L`` without those in the decade next to an end where ``L`` is a rounded zero
    of the loop at that end (``|L|`` under ``bounds`` of :func:`_zero_bounds`): the phase of a multiple zero at
    ``z = -1`` evaluated from a state-space realisation is rounding noise there. Data are kept whole: a sample is what was
    measured, however small, and the crossings of its interpolant are the interpolant's."""
    if resp.kind == "data":
        return xp, Lp
    lo, hi = math.log(grid.f[0]) + math.log(10.0), math.log(grid.f[-1]) - math.log(10.0)
    mag = np.abs(Lp)
    keep = ~(((xp <= lo) & (mag <= bounds["low"])) | ((xp >= hi) & (mag <= bounds["high"])))
    return xp[keep], Lp[keep]


def _end_crossings(dc: complex, top: complex, fs: float | None):
    """Phase crossovers at the ends of the axis: ``(f_hz, L)`` pairs."""
    out = []
    if _real_negative(dc):
        out.append((0.0, complex(dc.real)))
    if _real_negative(top):
        out.append((0.5 * fs if fs is not None else math.inf, complex(top.real)))
    return out


# ---------------------------------------------------------------- driver
def margins_of(resp: Response, grid: Grid) -> LoopMargins:
    """Margins of a read response on its analysis grid (see :func:`loop_margins`)."""
    f, L = grid.f, grid.L
    if f.size < 2:
        raise StageConfigError(f"expected at least 2 frequencies, received {f.size}", key="loop")
    x = np.log(f)
    edges = []
    xc, gain_edge, gain_intervals = _gain_crossings(resp, x, L)
    fc = np.exp(xc)
    Lc = resp.at_log(xc)
    pm = np.remainder(np.angle(Lc, deg=True), 360.0) - 180.0
    xp, Lp, phase_edge, axis_intervals = _phase_crossings(resp, x, L)
    bounds = _zero_bounds(resp, grid)
    xp, Lp = _off_rounded_end_zeros(resp, grid, bounds, xp, Lp)
    dc, top = _reached_ends(resp, grid, bounds)
    ends = _end_crossings(dc, top, resp.fs)
    axis_intervals, ends = _join_ends(axis_intervals, ends, f)
    f180 = np.r_[[fe for fe, _ in ends if fe == 0.0], np.exp(xp), [fe for fe, _ in ends if fe > 0.0]]
    L180 = [Le for fe, Le in ends if fe == 0.0] + list(Lp) + [Le for fe, Le in ends if fe > 0.0]
    with np.errstate(divide="ignore"):
        gm_db = -20.0 * np.log10(np.abs(np.array(L180, dtype=complex)))
    xm, vm, d = modulus_minima(resp, x, L)
    if resp.kind == "data":
        xm, vm = per_sample_minimum(resp, f, xm, vm)
    cands = [(math.exp(a), b, False) for a, b in zip(xm, vm)] + modulus_ends(resp, grid, d, dc, top)
    k_ms = int(np.argmin([c[1] for c in cands]))
    f_ms, mm, ms_edge = cands[k_ms]
    if gain_edge:
        edges.append("gain_crossover")
    if phase_edge:
        edges.append("phase_crossover")
    if ms_edge:
        edges.append("modulus_margin")
    edges += [f"{e}_end_unsettled" for e in grid.unsettled]
    notes = grid.notes + _rounding_notes(resp, grid) + _interval_notes(gain_intervals, axis_intervals)
    if pm.size:
        k = int(np.argmin(np.abs(pm)))
        fc_pm, pm_min = float(fc[k]), float(pm[k])
    else:
        fc_pm, pm_min = math.nan, math.inf
    if gm_db.size:
        k = int(np.argmin(np.abs(gm_db)))
        gm, fgm = float(gm_db[k]), float(f180[k])
    else:
        gm, fgm = math.inf, math.nan
    return LoopMargins(
        crossover_hz=fc_pm,
        phase_margin_deg=pm_min,
        gain_margin_db=gm,
        gain_margin_hz=fgm,
        modulus_margin=float(mm),
        peak_sensitivity_hz=float(f_ms),
        crossovers_hz=tuple(float(v) for v in fc),
        phase_margins_deg=tuple(float(v) for v in pm),
        phase_crossovers_hz=tuple(float(v) for v in f180),
        gain_margins_db=tuple(float(v) for v in gm_db),
        modulus_margins=tuple(float(v) for v in vm),
        modulus_margins_hz=tuple(float(math.exp(v)) for v in xm),
        crossover_intervals_hz=gain_intervals,
        phase_crossover_intervals_hz=axis_intervals,
        source=resp.kind,
        interpolation=resp.interpolation,
        f_range_hz=(float(f[0]), float(f[-1])),
        n_points=int(f.size) if resp.kind != "data" else int(data_f(resp, f).size),
        edge_hits=tuple(edges),
        notes=notes,
    )


def _interval_notes(gain_intervals, axis_intervals) -> tuple:
    """Notes on stretches where the loop lies on |L| = 1 or on the negative real axis."""
    out = []
    for what, after, intervals in (
            ("|L| = 1 (one gain crossover, its smallest phase margin)", "", gain_intervals),
            ("the negative real axis (one phase crossover, its gain margin closest to 0 dB)",
             "; every gain in the range of |L| there puts a closed-loop pole on the stability boundary", axis_intervals)):
        out += [f"the loop lies on {what} over {lo:.6g} .. {hi:.6g} Hz (within {_FLAT:g}){after}" for lo, hi in intervals]
    return tuple(out)


def _rounding_notes(resp: Response, grid: Grid) -> tuple:
    """A note (and a warning) where the response has lost its digits to rounding."""
    if resp.rounding is None:
        return ()
    with np.errstate(all="ignore"):
        rel = np.nan_to_num(resp.rounding(grid.f), nan=np.inf)
    bad = rel >= UNRELIABLE
    if not np.any(bad):
        return ()
    msg = (f"the transfer function's polynomials cancel to a relative rounding error of up to {float(rel.max()):.2g} "
           f"at {float(grid.f[bad][0]):g} .. {float(grid.f[bad][-1]):g} Hz (roots crowding z = 1 or s = 0): margins "
           "there are not reliable; give the loop as a state-space system built from its factors")
    warnings.warn(msg, RuntimeWarning, stacklevel=4)
    return (msg,)


def _mimo_channels(loop) -> int | None:
    """Number of channels of a MIMO loop (None for SISO)."""
    shape = None
    if hasattr(loop, "noutputs") and hasattr(loop, "ninputs") and not isinstance(loop, tuple):
        shape = (loop.noutputs, loop.ninputs)
    else:
        data = frd_arrays(loop)
        if data is not None and np.ndim(data[1]) == 3:
            shape = np.shape(data[1])[:2]
    if shape is None or tuple(shape) == (1, 1):
        return None
    if shape[0] != shape[1]:
        raise StageConfigError(f"expected a SISO or square MIMO loop, received {shape[0]} outputs x "
                               f"{shape[1]} inputs", key="loop")
    return int(shape[0])


def loop_margins(loop, *, f_min: float | None = None, f_max: float | None = None, n: int | None = None,
                 fs: float | None = None, channel: int | None = None, interpolation: str | None = None):
    """Crossover, phase, gain and modulus margins of a loop.

    Parameters
    ----------
    loop : callable, (f_hz, L), FRD, control.StateSpace, control.TransferFunction or control.FRD
        ``loop(f_hz) -> complex`` (the response ``L(j 2 pi f)``); data
        ``(f_hz, L)`` (ascending, at least 2 points; a point at ``f = 0`` gives
        ``L(0)``); a :class:`stagelab.linear.frd.FRD` (with ``dt``: sampled); or a python-control
        system, evaluated exactly (discrete ones at ``z = exp(j 2 pi f dt)``).
        A square MIMO system or data of shape ``(p, p, nf)`` is analysed one
        loop at a time (loop ``i`` broken at its input, the others closed).
    f_min, f_max : float, optional
        Starting range [Hz] for a callable (default 0.1-5000 Hz) or an LTI
        system (default: from its poles and zeros); extended where the
        magnitude has not settled. For data: the part of the data used.
    n : int, optional
        Log-spaced points of the starting range (default 2000 per decade).
    fs : float, optional
        Sampling frequency [Hz] of a discrete loop given as a callable or
        data (a discrete python-control system brings its own ``dt``). The
        analysis always ends at Nyquist ``fs/2``.
    channel : int, optional
        MIMO loops: the one channel to analyse.
    interpolation : {"log-polar", "re-im"}, optional
        Data only: how the samples are interpolated
        (:class:`stagelab.control.loopdata.FrdInterpolant`). ``"log-polar"``
        (default): cubic splines in ``log f`` of ``log|L|`` and of the
        unwrapped phase, the interpolant the tuner uses. ``"re-im"``: cubic
        splines in ``f`` of ``Re L`` and ``Im L``, python-control's
        ``stability_margins`` of an FRD (same crossings to rounding).

    Returns
    -------
    LoopMargins
        For a MIMO loop without ``channel``: a tuple of them, one per channel.

    Raises
    ------
    StageConfigError
        An input that is none of the above; bad data; ``fs`` not matching a
        system's ``dt``; a callable whose magnitude does not settle above its
        range (a sampled loop without ``fs``); ``interpolation`` for a loop
        that is not data.
    """
    p = _mimo_channels(loop)
    if p is not None and channel is None:
        return tuple(loop_margins(loop, f_min=f_min, f_max=f_max, n=n, fs=fs, channel=i,
                                  interpolation=interpolation) for i in range(p))
    resp = read_response(loop, fs, channel=channel, interpolation=interpolation)
    return margins_of(resp, analysis_grid(resp, f_min, f_max, n))


# ------------------------------------------------------------- Nyquist count
@dataclass(frozen=True)
class NyquistCount:
    """Clockwise encirclements of -1 by a loop's Nyquist contour, from frequency-response data.

    Attributes
    ----------
    encirclements : int or None
        ``N``, clockwise encirclements of -1 (negative: counter-clockwise);
        ``None`` when it cannot be determined from the data (see ``reason``).
        Closed-loop unstable poles ``Z = P + N`` with ``P`` the open-loop
        unstable poles (right half plane / outside the unit circle).
    integrators : int or None
        ``k``, poles at ``s = 0`` (``z = 1``) read from the low-frequency slope.
    reason : str
        Why ``encirclements`` is ``None`` ("" otherwise).
    """

    encirclements: int | None
    integrators: int | None
    reason: str = ""


def nyquist_count(loop, *, f_min: float | None = None, f_max: float | None = None, n: int | None = None,
                  fs: float | None = None, interpolation: str | None = None) -> NyquistCount:
    r"""Nyquist encirclement count of a SISO loop from its frequency response.

    The Nyquist contour (imaginary axis, or the unit circle for ``fs``) is
    indented around the ``k`` poles at ``s = 0`` (``z = 1``) so that they count
    as stable. With ``Delta`` the continuous (unwrapped) change of
    ``arg(1 + L)`` from ``f -> 0+`` to ``f -> inf`` (to Nyquist ``fs/2`` for a
    discrete loop), conjugate symmetry gives the other half of the contour and
    the indentation adds ``-k pi`` (there ``L ~ K / s^k`` is large), so the
    clockwise encirclements of -1 are

    .. math::

        N = \frac{k}{2} - \frac{\Delta}{\pi},

    and the closed loop has ``Z = P + N`` unstable poles. ``k`` is the rounded
    low-frequency slope of ``|L|`` (-20 k dB/decade). For the continuous case
    the part beyond the grid is neglected, which needs ``|L| < 1`` at its top.

    Parameters
    ----------
    loop :
        Any loop :func:`loop_margins` takes (SISO); the grid is chosen the same
        way, starting two decades below ``f_min`` for a callable.
    f_min, f_max, n, fs, interpolation :
        As for :func:`loop_margins`.

    Returns
    -------
    NyquistCount
    """
    resp = read_response(loop, fs, interpolation=interpolation)
    if resp.kind == "callable":
        f_min = (0.1 if f_min is None else f_min) * 1e-2
        n = None if n is None else int(n * 1.4)
    grid = analysis_grid(resp, f_min, f_max, n)
    f, L = grid.f, grid.L
    if f.size < 16:
        return NyquistCount(None, None, f"only {f.size} frequencies; the count needs at least 16")
    if not np.all(np.isfinite(L)) or np.any(L == 0):
        return NyquistCount(None, None, "the loop response has zero or non-finite values on the grid")
    slope = (math.log(abs(L[1])) - math.log(abs(L[0]))) / (math.log(f[1]) - math.log(f[0]))
    k = int(round(-slope))
    if abs(-slope - k) > 0.15 or k < 0:
        return NyquistCount(None, None, f"low-frequency slope {20 * slope:.1f} dB/decade is not -20 k dB/decade "
                                        f"at {f[0]:g} Hz; start the data lower")
    tail = abs(L[-1])
    if resp.fs is None and tail >= 0.5:
        return NyquistCount(None, k, f"|L| = {tail:.3g} at {f[-1]:g} Hz; the count needs |L| << 1 at the top "
                                     "of the grid (raise f_max)")
    ph = np.unwrap(np.angle(1.0 + L))
    if np.max(np.abs(np.diff(ph))) > 0.5 * math.pi:
        return NyquistCount(None, k, "arg(1 + L) jumps by more than 90 deg between grid points (the loop passes "
                                     "too close to -1 for this grid); refine the grid")
    delta = ph[-1] - ph[0]
    N = 0.5 * k - delta / math.pi
    Ni = int(round(N))
    if abs(N - Ni) > 0.2:
        return NyquistCount(None, k, f"non-integer count {N:.2f} (grid too coarse or data too short)")
    return NyquistCount(Ni, k, "")
