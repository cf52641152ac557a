"""Loop margins from frequency-response data.

Parametric margins (roots of polynomials built from a 30th-order loop) are
numerically fragile, so every margin here is computed from the loop's
frequency response on a dense logarithmic grid and then refined:

* gain crossovers ``|L| = 1``: sign changes of ``log|L|``, refined with Brent's
  method when the loop is a callable (linear interpolation in ``log f`` for
  data);
* phase crossovers ``arg L = -180 deg (mod 360)``: sign changes of
  ``arg(-L)`` where ``Re L < 0`` (no phase unwrapping needed);
* modulus margin ``1 / max|S| = min |1 + L|``: grid minimum refined with a
  bounded scalar minimisation.

The reported gain margin follows python-control's ``stability_margins``: of
all phase crossovers, the one whose margin is closest to 0 dB (a negative
value in dB is a *lower* gain margin, the factor by which the gain may drop);
the phase margin is the one of smallest magnitude. Margins say nothing about
closed-loop stability on their own; check it with the closed-loop poles.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import optimize

from stagelab.errors import StageConfigError

__all__ = ["LoopMargins", "loop_margins", "frequency_grid", "NyquistCount", "nyquist_count"]


def frequency_grid(f_min: float, f_max: float, n: int) -> np.ndarray:
    """Logarithmic grid [Hz] of ``n`` points from ``f_min`` to ``f_max``."""
    if not (0 < f_min < f_max):
        raise StageConfigError(f"expected 0 < f_min < f_max, received {f_min!r}, {f_max!r}", key="f_min")
    if n < 16:
        raise StageConfigError(f"expected at least 16 grid points, received {n}", key="n")
    return np.geomspace(f_min, f_max, int(n))


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a SISO loop ``L``.

    Attributes
    ----------
    crossover_hz : float
        Gain crossover [Hz] at which the phase margin is taken (NaN if none).
    phase_margin_deg : float
        Phase margin [deg] (smallest in magnitude over all crossovers).
    gain_margin_db : float
        Gain margin [dB] closest to 0 dB over all phase crossovers (inf if
        none); negative = lower gain margin.
    gain_margin_hz : float
        Phase crossover of that gain margin [Hz].
    modulus_margin : float
        ``1 / max|S| = min |1 + L|`` [-].
    peak_sensitivity_hz : float
        Frequency of ``max|S|`` [Hz].
    crossovers_hz, phase_margins_deg : tuple of float
        All gain crossovers and their phase margins.
    phase_crossovers_hz, gain_margins_db : tuple of float
        All phase crossovers and their gain margins.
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


def _interp_root(x0, x1, y0, y1):
    return x0 - y0 * (x1 - x0) / (y1 - y0)


def loop_margins(loop, *, f_min: float = 0.1, f_max: float = 5000.0, n: int = 20000, fs: float | None = None) -> LoopMargins:
    """Crossover, phase, gain and modulus margins of a SISO loop.

    Parameters
    ----------
    loop : callable or tuple
        ``loop(f_hz) -> complex ndarray``, the loop response ``L(j 2 pi f)``;
        or ``(f_hz, L)`` arrays (frequency-response data, ``f_hz`` ascending).
    f_min, f_max : float
        Grid range [Hz] for a callable loop. With ``fs`` the upper end is
        clipped just below Nyquist.
    n : int
        Number of log-spaced grid points for a callable loop.
    fs : float, optional
        Sampling frequency of a discrete loop [Hz].

    Returns
    -------
    LoopMargins
    """
    if callable(loop):
        if fs is not None:
            f_max = min(f_max, 0.5 * fs * (1.0 - 1e-9))
        f = frequency_grid(f_min, f_max, n)
        L = np.asarray(loop(f), dtype=complex)
        func = loop
    else:
        try:
            f, L = loop
        except (TypeError, ValueError):
            raise StageConfigError(
                f"expected a callable or a (f_hz, response) pair, received {type(loop).__name__}", key="loop"
            ) from None
        f = np.asarray(f, dtype=float)
        L = np.asarray(L, dtype=complex)
        if f.shape != L.shape or f.ndim != 1 or f.size < 16 or np.any(np.diff(f) <= 0):
            raise StageConfigError(
                f"expected ascending 1-D frequencies and a response of the same shape (>= 16 points), "
                f"received shapes {f.shape} and {L.shape}",
                key="loop",
            )
        func = None
    if not np.all(np.isfinite(L)):
        raise StageConfigError("the loop response has non-finite values on the grid", key="loop")

    logf = np.log(f)

    def ev(x):
        return complex(func(np.array([math.exp(x)]))[0])

    # --- gain crossovers: log|L| = 0
    g = np.log(np.abs(L))
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
    wc = []
    for i in idx:
        if func is not None:
            x = optimize.brentq(lambda x: math.log(abs(ev(x))), logf[i], logf[i + 1], xtol=1e-14)
        else:
            x = _interp_root(logf[i], logf[i + 1], g[i], g[i + 1])
        wc.append(x)
    fc = np.exp(np.array(wc))
    if func is not None:
        Lc = np.array([ev(x) for x in wc], dtype=complex)
    else:
        Lc = np.interp(wc, logf, L.real) + 1j * np.interp(wc, logf, L.imag) if wc else np.array([], complex)
    pm = np.remainder(np.angle(Lc, deg=True), 360.0) - 180.0

    # --- phase crossovers: arg(-L) = 0 with Re L < 0
    a = np.angle(-L)
    idx = np.nonzero((np.sign(a[:-1]) * np.sign(a[1:]) < 0) & (np.abs(a[:-1] - a[1:]) < math.pi))[0]
    w180, L180 = [], []
    for i in idx:
        if func is not None:
            x = optimize.brentq(lambda x: np.angle(-ev(x)), logf[i], logf[i + 1], xtol=1e-14)
            Lx = ev(x)
        else:
            x = _interp_root(logf[i], logf[i + 1], a[i], a[i + 1])
            Lx = complex(np.interp(x, logf, L.real), np.interp(x, logf, L.imag))
        if Lx.real < 0:
            w180.append(x)
            L180.append(Lx)
    f180 = np.exp(np.array(w180))
    with np.errstate(divide="ignore"):
        gm_db = -20.0 * np.log10(np.abs(np.array(L180, dtype=complex)))

    # --- modulus margin: min |1 + L|
    d = np.abs(1.0 + L)
    i = int(np.argmin(d))
    if func is not None:
        lo, hi = logf[max(i - 1, 0)], logf[min(i + 1, f.size - 1)]
        res = optimize.minimize_scalar(lambda x: abs(1.0 + ev(x)), bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-12})
        xm, mm = (res.x, res.fun) if res.fun <= d[i] else (logf[i], d[i])
    else:
        xm, mm = logf[i], d[i]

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
        peak_sensitivity_hz=float(math.exp(xm)),
        crossovers_hz=tuple(float(x) for x in fc),
        phase_margins_deg=tuple(float(x) for x in pm),
        phase_crossovers_hz=tuple(float(x) for x in f180),
        gain_margins_db=tuple(float(x) for x in gm_db),
    )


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


def nyquist_count(loop, *, f_min: float = 0.1, f_max: float = 5000.0, n: int = 20000,
                  fs: float | None = None) -> NyquistCount:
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
    the part beyond ``f_max`` is neglected, which needs ``|L(f_max)| < 1``.

    Parameters
    ----------
    loop : callable or tuple
        ``loop(f_hz) -> complex`` or ``(f_hz, L)`` data, as for :func:`loop_margins`.
        A callable is also evaluated two decades below ``f_min`` for the slope.
    f_min, f_max, n, fs :
        As for :func:`loop_margins`.

    Returns
    -------
    NyquistCount
    """
    if callable(loop):
        if fs is not None:
            f_max = 0.5 * float(fs) * (1.0 - 1e-9)
        f = frequency_grid(f_min * 1e-2, f_max, int(n * 1.4))
        L = np.asarray(loop(f), dtype=complex)
    else:
        f, L = (np.asarray(a) for a in loop)
        f = np.asarray(f, dtype=float)
        L = np.asarray(L, dtype=complex)
        if f.shape != L.shape or f.ndim != 1 or f.size < 16 or np.any(np.diff(f) <= 0):
            raise StageConfigError("expected ascending 1-D frequencies and a response of the same shape", key="loop")
    if not np.all(np.isfinite(L)) or np.any(L == 0):
        return NyquistCount(None, None, "the loop response has zero or non-finite values on the grid")
    slope = (math.log(abs(L[1])) - math.log(abs(L[0]))) / (math.log(f[1]) - math.log(f[0]))
    k = int(round(-slope))
    if abs(-slope - k) > 0.15 or k < 0:
        return NyquistCount(None, None, f"low-frequency slope {20 * slope:.1f} dB/decade is not -20 k dB/decade "
                                        f"at {f[0]:g} Hz; start the data lower")
    tail = abs(L[-1])
    if fs is None and tail >= 0.5:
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
