"""Second-order-section cascades: discretisation, frequency response, filtering.

Conventions
-----------
*Continuous* SOS: array of shape (n, 6), row ``[b0, b1, b2, a0, a1, a2]``
meaning ``(b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2)``.

*Discrete* SOS: scipy's convention, row ``[b0, b1, b2, 1, a1, a2]`` meaning
``(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``.

A cascade is the product of its rows. Cascades are never multiplied out into
one high-order polynomial (a 30th-order polynomial loses all digits of its
roots in double precision).
"""

from __future__ import annotations

import math

import numpy as np

from stagelab.errors import ModelError, StageConfigError

__all__ = [
    "as_sos",
    "tustin",
    "delay_section",
    "freqresp_continuous",
    "freqresp_discrete",
    "sos_step",
    "sos_step_py",
    "sos_filter",
    "sos_gain",
]


def as_sos(sos, *, discrete: bool = False, name: str = "sos") -> np.ndarray:
    """Validate and return a float array of shape (n, 6).

    Raises
    ------
    StageConfigError
        If the shape is not (n, 6), entries are not finite, a section has a
        zero denominator, or (``discrete=True``) ``a0 != 1``.
    """
    arr = np.atleast_2d(np.asarray(sos, dtype=float))
    if arr.ndim != 2 or arr.shape[1] != 6 or arr.shape[0] < 1:
        raise StageConfigError(f"expected an array of shape (n, 6) with n >= 1, received shape {np.shape(sos)}", key=name)
    if not np.all(np.isfinite(arr)):
        raise StageConfigError("expected finite coefficients, received NaN or inf", key=name)
    if np.any(np.all(arr[:, 3:] == 0.0, axis=1)):
        raise StageConfigError("a section has an all-zero denominator", key=name)
    if discrete and not np.allclose(arr[:, 3], 1.0, rtol=0, atol=1e-14):
        raise StageConfigError(
            f"discrete sections must have a0 = 1, received a0 = {arr[:, 3].tolist()}", key=name
        )
    return arr


# ---------------------------------------------------------------- Tustin
def tustin(sos_c, fs: float, prewarp_hz=None) -> np.ndarray:
    """Discretise a continuous SOS cascade section by section (bilinear transform).

    Each section ``i`` is mapped with

    .. math::

        s = c_i \\frac{1 - z^{-1}}{1 + z^{-1}}, \\qquad
        c_i = \\begin{cases} 2 f_s & \\text{no pre-warping} \\\\
              \\omega_{p,i} / \\tan(\\omega_{p,i} / (2 f_s)) & \\text{pre-warped at } \\omega_{p,i}
              \\end{cases}

    so that the discrete section equals the continuous one exactly at
    :math:`\\omega_{p,i}` (a notch keeps its centre frequency). Multiplying
    numerator and denominator by :math:`(1 + z^{-1})^2`,
    ``b0 s^2 + b1 s + b2`` becomes
    ``(b0 c^2 + b1 c + b2) + 2 (b2 - b0 c^2) z^-1 + (b0 c^2 - b1 c + b2) z^-2``.
    A first-order section (``a0 = b0 = 0``) is multiplied by ``(1 + z^-1)``
    only, ``b1 s + b2 -> (b1 c + b2) + (b2 - b1 c) z^-1``, and a constant stays
    a constant, so that no pole-zero pair at ``z = -1`` (on the unit circle) is
    left to cancel up to rounding.

    Parameters
    ----------
    sos_c : array_like, shape (n, 6)
        Continuous sections.
    fs : float
        Sampling frequency [Hz].
    prewarp_hz : None, float or array_like of shape (n,)
        Pre-warping frequency per section [Hz]; ``None``, ``0`` or ``NaN``
        means plain Tustin (``c = 2 fs``) for that section.

    Returns
    -------
    ndarray, shape (n, 6)
        Discrete sections with ``a0 = 1``.

    Raises
    ------
    StageConfigError
        If ``fs <= 0`` or a pre-warping frequency is at or above Nyquist.
    """
    sos_c = as_sos(sos_c)
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
    n = sos_c.shape[0]
    if prewarp_hz is None:
        fp = np.full(n, np.nan)
    else:
        fp = np.broadcast_to(np.asarray(prewarp_hz, dtype=float), (n,)).copy()
    fp[fp == 0.0] = np.nan
    out = np.empty_like(sos_c)
    for i in range(n):
        if np.isnan(fp[i]):
            c = 2.0 * fs
        else:
            if not (0.0 < fp[i] < 0.5 * fs):
                raise StageConfigError(
                    f"pre-warping frequency {fp[i]:g} Hz of section {i} must lie in (0, fs/2 = {0.5 * fs:g} Hz); "
                    "a notch above Nyquist cannot be discretised - remove it or raise fs",
                    key=f"sections[{i}]",
                )
            wp = 2.0 * math.pi * fp[i]
            c = wp / math.tan(wp / (2.0 * fs))
        b0, b1, b2, a0, a1, a2 = sos_c[i]
        order = 2 if a0 != 0.0 else (1 if a1 != 0.0 else 0)
        if (order < 2 and b0 != 0.0) or (order < 1 and b1 != 0.0):
            raise ModelError(f"section {i} is improper (numerator degree above denominator degree): "
                             f"{sos_c[i].tolist()}")
        c2 = c * c
        if order == 2:
            num = np.array([b0 * c2 + b1 * c + b2, 2.0 * (b2 - b0 * c2), b0 * c2 - b1 * c + b2])
            den = np.array([a0 * c2 + a1 * c + a2, 2.0 * (a2 - a0 * c2), a0 * c2 - a1 * c + a2])
        elif order == 1:
            # first-order section: multiply by (1 + z^-1) only, else a pole and a zero at z = -1 (on the
            # unit circle) would cancel only up to rounding
            num = np.array([b1 * c + b2, b2 - b1 * c, 0.0])
            den = np.array([a1 * c + a2, a2 - a1 * c, 0.0])
        else:
            num = np.array([b2, 0.0, 0.0])
            den = np.array([a2, 0.0, 0.0])
        if den[0] == 0.0:
            raise ModelError(
                f"section {i} has a pole at s = +c = {c:g} rad/s (c = 2 fs without pre-warping), which the "
                "bilinear map sends to z = infinity; expected no pole at s = +c - change the section or fs"
            )
        out[i, :3] = num / den[0]
        out[i, 3:] = den / den[0]
    return out


def delay_section() -> np.ndarray:
    """One-sample computation delay ``z^-1`` as a discrete section, shape (1, 6)."""
    return np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])


# ------------------------------------------------------- frequency response
def freqresp_continuous(sos_c, f_hz) -> np.ndarray:
    """Response of a continuous SOS cascade at ``s = j 2 pi f`` (product of sections)."""
    sos_c = as_sos(sos_c)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    out = np.ones_like(s)
    for b0, b1, b2, a0, a1, a2 in sos_c:
        out = out * ((b0 * s + b1) * s + b2) / ((a0 * s + a1) * s + a2)
    return out


def freqresp_discrete(sos_d, f_hz, fs: float) -> np.ndarray:
    """Response of a discrete SOS cascade at ``z = exp(j 2 pi f / fs)``."""
    sos_d = as_sos(sos_d)
    q = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / float(fs))  # z^-1
    out = np.ones_like(q)
    for b0, b1, b2, a0, a1, a2 in sos_d:
        out = out * (b0 + (b1 + b2 * q) * q) / (a0 + (a1 + a2 * q) * q)
    return out


def sos_gain(sos, *, discrete: bool) -> float:
    """Static gain of a cascade (``s = 0`` or ``z = 1``); inf with an integrator."""
    sos = as_sos(sos)
    with np.errstate(divide="ignore", invalid="ignore"):
        if discrete:
            return float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))
        return float(np.prod(sos[:, 2] / sos[:, 5]))


# --------------------------------------------------------------- filtering
def sos_step_py(sos, state, u):
    """One sample of a discrete SOS cascade, transposed direct form II.

    Per section (``a0 = 1``)::

        y      = b0 u + s[0]
        s[0]  <- b1 u - a1 y + s[1]
        s[1]  <- b2 u - a2 y

    and the section's ``y`` is the next section's ``u``.

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Discrete sections (float64, ``a0 = 1``).
    state : ndarray, shape (n, 2)
        Filter state, updated in place (start from zeros).
    u : float
        Input sample.

    Returns
    -------
    float
        Output sample.
    """
    x = u
    for i in range(sos.shape[0]):
        y = sos[i, 0] * x + state[i, 0]
        state[i, 0] = sos[i, 1] * x - sos[i, 4] * y + state[i, 1]
        state[i, 1] = sos[i, 2] * x - sos[i, 5] * y
        x = y
    return x


try:  # numba is a dependency; keep a pure-Python fallback for debugging
    import numba as _numba

    from stagelab import _numba_cache  # noqa: F401  (stagelab's kernel cache location; before the @njit below)

    sos_step = _numba.njit(cache=True, nogil=True)(sos_step_py)
    sos_step.__doc__ = sos_step_py.__doc__
except Exception:  # pragma: no cover - numba missing or broken
    sos_step = sos_step_py


def sos_filter(sos_d, u, state=None) -> np.ndarray:
    """Filter a sequence with a discrete SOS cascade (loop over :func:`sos_step`).

    Parameters
    ----------
    sos_d : array_like, shape (n, 6)
        Discrete sections.
    u : array_like, shape (N,)
        Input samples.
    state : ndarray, shape (n, 2), optional
        Initial state, updated in place; zeros if omitted.
    """
    sos_d = np.ascontiguousarray(as_sos(sos_d, discrete=True))
    u = np.asarray(u, dtype=float)
    if state is None:
        state = np.zeros((sos_d.shape[0], 2))
    y = np.empty_like(u)
    for k in range(u.shape[0]):
        y[k] = sos_step(sos_d, state, u[k])
    return y
