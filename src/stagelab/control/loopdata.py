"""Loop and plant responses: one reader for every input, one interpolant for measured data.

Everything that analyses or tunes a loop takes the same inputs and reads them
here into a :class:`Response`:

* a callable ``f_hz -> complex`` (exact, nothing else known about it);
* frequency-response data ``(f_hz, H)``, a :class:`stagelab.linear.frd.FRD`
  or a python-control ``FrequencyResponseData``, interpolated by
  :class:`FrdInterpolant` (a sampled-data FRD with ``dt`` is analysed up to
  its Nyquist frequency);
* a python-control ``StateSpace`` or ``TransferFunction``, evaluated exactly
  at ``s = j 2 pi f`` (``z = exp(j 2 pi f dt)`` when discrete), with its
  poles and zeros kept for the choice of the frequency grid.

A MIMO (square) loop is read one loop at a time: channel ``i`` broken with
the other loops closed, ``l_i = 1 / [(I + L)^-1]_ii - 1`` (the return ratio at
the loop's input ``i``).

Measured data are interpolated between the samples by cubic splines in
``log f`` of ``log|H|`` and of the unwrapped phase, ``"log-polar"`` (a
resonance, a power law and a pure delay are all smooth in these coordinates;
the real and imaginary parts are not). ``"re-im"`` is python-control's
``FrequencyResponseData(..., smooth=True)``: cubic splines in ``f`` of
``Re H`` and ``Im H`` (FITPACK's interpolating ``splprep(s=0)``, i.e.
not-a-knot, quadratic for 3 points, linear for 2), kept to reproduce
python-control's numbers. Outside the data the interpolant is NaN: nothing is
extrapolated.
"""

from __future__ import annotations

import math
import sys
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.linear.frd import FRD

__all__ = ["FrdInterpolant", "Response", "read_response", "frd_arrays", "is_lti", "lti_zpk", "root_features", "sos_features"]

UNRELIABLE = 1e-3  # relative rounding error of a response beyond which its values are not trusted [-]
_INTEGRATOR = 1e-7  # |root| [rad/s] below this times the largest (times fs when discrete): an integrator [-]

INTERPOLATIONS = {
    "log-polar": "cubic splines in log f of log|L| and of the unwrapped phase",
    "re-im": "cubic splines in f of Re L and Im L (python-control's FRD smooth=True)",
}


class FrdInterpolant:
    """Frequency-response data as a function of frequency.

    Cubic splines (not-a-knot; a parabola for three points, linear for two)
    through the samples, which are reproduced exactly: ``"log-polar"`` in
    ``x = log f`` of ``log|H|`` and of the unwrapped phase, ``"re-im"`` in
    ``f`` of ``Re H`` and ``Im H`` (python-control's interpolating FRD).

    Parameters
    ----------
    f_hz : array_like
        Ascending positive frequencies [Hz], at least 2.
    H : array_like of complex
        Response at ``f_hz``, finite and non-zero.
    method : {"log-polar", "re-im"}
        Interpolation coordinates.
    knots : tuple of (float, complex), optional
        Extra samples below ``f_hz`` that shape a ``"re-im"`` spline without
        widening its range (python-control keeps a sample at ``f = 0`` in
        its spline).
    """

    def __init__(self, f_hz, H, method: str = "log-polar", knots: tuple = ()) -> None:
        f = np.asarray(f_hz, dtype=float)
        H = np.asarray(H, dtype=complex)
        self.f_hz = f
        self.H = H
        self.x = np.log(f)
        self.method = _interpolation_name(method)
        if self.method == "re-im":
            u = np.r_[[k[0] for k in knots], f]
            y = np.r_[[k[1] for k in knots], H]
            re, im = _spline(u, y.real), _spline(u, y.imag)
            self._at = lambda x: re(np.exp(x)) + 1j * im(np.exp(x))
        else:
            logm, ph = _spline(self.x, np.log(np.abs(H))), _spline(self.x, np.unwrap(np.angle(H)))
            self._at = lambda x: np.exp(logm(x) + 1j * ph(x))

    @property
    def band(self) -> tuple[float, float]:
        """First and last data frequency [Hz]."""
        return float(self.f_hz[0]), float(self.f_hz[-1])

    def at_log(self, x) -> np.ndarray:
        """Response at ``log f`` (no range check)."""
        return np.asarray(self._at(np.asarray(x, dtype=float)), dtype=complex)

    def __call__(self, f_hz) -> np.ndarray:
        """Response at ``f_hz`` [Hz]; NaN outside the data."""
        f = np.asarray(f_hz, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.log(f)
        inside = (x >= self.x[0] - 1e-12) & (x <= self.x[-1] + 1e-12)
        out = self.at_log(np.clip(np.where(np.isfinite(x), x, self.x[0]), self.x[0], self.x[-1]))
        return np.where(inside, out, np.nan + 0j)


def _interpolation_name(method) -> str:
    if method not in INTERPOLATIONS:
        raise StageConfigError(f"expected interpolation {' or '.join(map(repr, INTERPOLATIONS))}, received {method!r}",
                               key="interpolation")
    return str(method)


def _spline(x: np.ndarray, y: np.ndarray):
    """Interpolating cubic spline (not-a-knot), linear through two points."""
    from scipy.interpolate import CubicSpline  # scipy.interpolate loads scipy.optimize (~0.5 s): loaded when used
    return CubicSpline(x, y) if x.size >= 3 else (lambda t, a=x, b=y: np.interp(t, a, b))


@dataclass(frozen=True, eq=False)
class Response:
    """A SISO response read from any supported input.

    Attributes
    ----------
    func : callable
        ``f_hz -> complex ndarray``: exact for ``kind`` "lti" and "callable",
        the interpolant (times any exact factors) for "data".
    kind : {"lti", "callable", "data"}
        What the response was read from.
    fs : float or None
        Sampling frequency [Hz] of a discrete response.
    data_f : ndarray or None
        Data frequencies [Hz] (kind "data").
    features_hz, dampings : ndarray
        Natural frequencies [Hz] and damping ratios [-] of the poles and zeros
        (kind "lti"; empty otherwise).
    dc : complex
        Response at ``f = 0`` (NaN when infinite or unknown).
    top : complex
        Response at Nyquist ``fs/2`` (discrete) or at ``f -> inf`` (continuous
        LTI); NaN when unknown.
    interpolation : str
        How data are interpolated ("" when exact).
    rounding : callable or None
        ``f_hz -> `` relative rounding error of ``func`` [-], where it is known
        (a transfer function evaluated from its polynomials); None otherwise.
    """

    func: Callable
    kind: str
    fs: float | None = None
    data_f: np.ndarray | None = None
    features_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dampings: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dc: complex = complex(math.nan, math.nan)
    top: complex = complex(math.nan, math.nan)
    interpolation: str = ""
    rounding: Callable | None = None

    @property
    def band(self) -> tuple[float, float] | None:
        """Data range [Hz] (None: unbounded)."""
        return None if self.data_f is None else (float(self.data_f[0]), float(self.data_f[-1]))

    def __call__(self, f_hz) -> np.ndarray:
        return np.asarray(self.func(np.asarray(f_hz, dtype=float)), dtype=complex)

    def at_log(self, x) -> np.ndarray:
        """Response at ``log f = x`` (``f`` [Hz]; array of any shape), floating-point errors ignored."""
        x = np.asarray(x, dtype=float)
        if not x.size:
            return np.zeros(x.shape, dtype=complex)
        with np.errstate(all="ignore"):
            return np.asarray(self(np.exp(x.ravel())), dtype=complex).reshape(x.shape)

    def series(self, other: Callable, *, features_hz=(), dampings=()) -> "Response":
        """This response times an exact factor ``other(f_hz)`` (e.g. a controller)."""
        f0 = _probe(other, 0.0)
        ft = _probe(other, 0.5 * self.fs) if self.fs is not None else complex(math.nan, math.nan)
        return Response(
            func=lambda f, a=self.func, b=other: np.asarray(a(f), complex) * np.asarray(b(f), complex),
            kind=self.kind,
            fs=self.fs,
            data_f=self.data_f,
            features_hz=np.r_[self.features_hz, np.asarray(features_hz, float)],
            dampings=np.r_[self.dampings, np.asarray(dampings, float)],
            dc=self.dc * f0,
            top=self.top * ft,
            interpolation=self.interpolation,
            rounding=self.rounding,
        )


def _probe(func, f: float) -> complex:
    """``func(f)`` at one frequency; NaN when it is not finite or cannot be evaluated there."""
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            v = complex(np.asarray(func(np.array([float(f)])), dtype=complex).ravel()[0])
    except (ZeroDivisionError, FloatingPointError, ArithmeticError, ValueError, np.linalg.LinAlgError):
        return complex(math.nan, math.nan)
    return v if np.isfinite(v) else complex(math.nan, math.nan)


# ------------------------------------------------------------------ data
def _check_data(f, H, name: str, min_points: int):
    f = np.asarray(f, dtype=float)
    H = np.asarray(H, dtype=complex)
    if f.ndim != 1 or f.shape != H.shape or f.size < min_points or not np.all(np.diff(f) > 0) or not np.all(f >= 0):
        what = ("non-finite frequencies" if not np.all(np.isfinite(f)) else
                "frequencies not ascending or negative" if f.ndim == 1 and f.shape == H.shape
                and f.size >= min_points else "")
        raise StageConfigError(
            "expected frequency-response data (f_hz, H): ascending non-negative 1-D frequencies [Hz] and a "
            f"complex response of the same shape (>= {min_points} points); received shapes {f.shape} and {H.shape}"
            + (f" with {what}" if what else ""),
            key=name,
        )
    bad = ~np.isfinite(H) | (H == 0)
    if np.any(bad):
        raise StageConfigError(f"received {int(bad.sum())} zero or non-finite value(s) in the {name} data (first at "
                               f"{f[bad][0]:g} Hz: {complex(H[bad][0])}); expected finite non-zero values", key=name)
    return f, H


def _call_loop(func, f, name):
    """``func(f)`` as a complex array of the shape of ``f``; a one-line error naming what came back otherwise."""
    try:
        out = np.asarray(func(f), dtype=complex)
    except (ArithmeticError, ValueError, TypeError) as exc:
        raise StageConfigError(f"received {type(exc).__name__} ({exc}) from the {name} callable at {np.size(f)} "
                               "frequencies; expected f_hz -> complex response", key=name) from None
    if out.shape != np.shape(f):
        raise StageConfigError(f"received shape {out.shape} from the {name} callable for frequencies of shape "
                               f"{np.shape(f)}; expected one complex value per frequency", key=name)
    return out


def _control_module():
    """python-control, if the caller has imported it (its objects cannot exist otherwise)."""
    return sys.modules.get("control")


def _is_control(obj, *names: str) -> bool:
    ct = _control_module()
    return ct is not None and any(isinstance(obj, getattr(ct, n)) for n in names)


def is_lti(obj) -> bool:
    """A python-control ``StateSpace`` or ``TransferFunction``."""
    return _is_control(obj, "StateSpace", "TransferFunction")


def frd_arrays(obj, name: str = "loop"):
    """``(f_hz, H)`` of an FRD object, or None when ``obj`` is not one.

    ``H`` has shape ``(nf,)`` (SISO) or ``(p, m, nf)`` (MIMO). Accepted: a
    python-control ``FrequencyResponseData`` (``omega`` [rad/s]), a
    :class:`stagelab.linear.frd.FRD` and a pair ``(f_hz, H)``.
    """
    if _is_control(obj, "FrequencyResponseData"):
        data = getattr(obj, "frdata", None)
        if data is None:  # python-control < 0.10.1
            data = obj.fresp
        f = np.asarray(obj.omega, float) / (2.0 * math.pi)
        H = np.asarray(data, complex)
        return f, (H.reshape(-1) if H.shape[:2] == (1, 1) else H)
    if isinstance(obj, FRD):
        G = np.asarray(obj.G, complex)
        return np.asarray(obj.freqs_hz, float), (G[:, 0, 0] if G.shape[1:] == (1, 1) else np.moveaxis(G, 0, 2))
    if isinstance(obj, tuple) and len(obj) == 2 and not callable(obj[0]):
        try:
            return np.asarray(obj[0], dtype=float), np.asarray(obj[1], dtype=complex)
        except (TypeError, ValueError) as exc:
            raise StageConfigError(f"received (f_hz, H) that are not numeric arrays ({exc}); expected frequencies "
                                   "[Hz] and a complex response", key=name) from None
    return None


def _data_response(f, H, fs, name, min_points, method) -> Response:
    if H.ndim != 1:
        raise StageConfigError(f"expected SISO data, received a response of shape {H.shape}", key=name)
    f, H = _check_data(f, H, name, min_points)
    dc = complex(math.nan, math.nan)
    knots = ()
    if f[0] == 0.0:
        dc, f, H = complex(H[0]), f[1:], H[1:]
        knots = ((0.0, dc),)
    top = complex(math.nan, math.nan)
    if fs is not None and math.isclose(f[-1], 0.5 * fs, rel_tol=1e-12):
        top = complex(H[-1])
    if f.size < 2:
        raise StageConfigError(f"expected at least 2 data points at f > 0, received {f.size}", key=name)
    interp = FrdInterpolant(f, H, method, knots)
    return Response(interp, "data", fs=fs, data_f=f, dc=dc, top=top, interpolation=INTERPOLATIONS[interp.method])


# ------------------------------------------------------------------- LTI
def root_features(roots, dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies and damping ratios of poles or zeros.

    Parameters
    ----------
    roots : array_like of complex
        s-plane roots [rad/s], or z-plane roots with ``dt``.
    dt : float, optional
        Sampling period [s]; a z-plane root ``r`` is mapped to ``log(r) / dt``.

    Returns
    -------
    f_n : ndarray
        Natural frequencies [Hz]; integrators (``s = 0``, ``z = 1``) are left out.
    zeta : ndarray
        Damping ratios [-] (negative for unstable roots).
    """
    r = np.asarray(roots, dtype=complex).ravel()
    r = r[np.isfinite(r)]
    if dt is not None:
        r = r[np.abs(r) > 1e-300]
        r = np.log(r) / dt
    wn = np.abs(r)
    # integrators (s = 0, z = 1, up to rounding) set no frequency of their own; a multiple root there is
    # rounded to a cluster of radius ~eps^(1/k) (a loop-at-a-time MIMO loop's closed integrators gave 1e-15 ..
    # 3e-5 rad/s, and a grid 8 decades longer); a slow root dropped with them is covered by the grid's extension
    keep = wn > _INTEGRATOR * (1.0 / dt if dt is not None else max(1.0, float(wn.max(initial=0.0))))
    wn, r = wn[keep], r[keep]
    return wn / (2.0 * math.pi), np.clip(-r.real / wn, -1.0, 1.0)


def sos_features(sos, fs: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] and damping ratios [-] of the poles and zeros of an SOS cascade.

    Parameters
    ----------
    sos : array_like, shape (n, 6)
        Continuous sections, or discrete ones (rows in ``z^-1``) with ``fs``.
    fs : float, optional
        Sampling frequency [Hz] of discrete sections.
    """
    roots = []
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    for row in sos:
        for poly in (row[:3], row[3:]):
            p = np.trim_zeros(poly, "f") if fs is None else np.trim_zeros(poly, "b")
            if p.size > 1:
                roots.append(np.roots(p))
    if not roots:
        return np.zeros(0), np.zeros(0)
    return root_features(np.concatenate(roots), None if fs is None else 1.0 / fs)


def _ss_eval(A, B, C, D, s) -> np.ndarray:
    """``C (s I - A)^-1 B + D`` for each ``s`` (shape (ns, p, m)); chunked batched solves."""
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    n = A.shape[0]
    out = np.empty((s.size, C.shape[0], B.shape[1]), dtype=complex)
    if n == 0:
        out[:] = D
        return out
    eye = np.eye(n)
    step = max(1, 4_000_000 // (n * n))
    for k in range(0, s.size, step):
        sk = s[k:k + step]
        with np.errstate(all="ignore"):
            try:
                x = np.linalg.solve(sk[:, None, None] * eye - A, np.broadcast_to(B, (sk.size, n, B.shape[1])))
            except np.linalg.LinAlgError:
                x = np.stack([_solve_or_inf(z * eye - A, B) for z in sk])
        out[k:k + step] = C @ x + D
    return out


def _solve_or_inf(M, B):
    try:
        return np.linalg.solve(M, B)
    except np.linalg.LinAlgError:
        return np.full(B.shape, np.inf + 0j)


def _lti_matrices(obj, name):
    ct = _control_module()
    dt = _sampling_period(obj, name)
    try:
        sys_ss = ct.ss(obj) if not isinstance(obj, ct.StateSpace) else obj
    except ValueError as exc:
        raise StageConfigError(f"cannot realise the {type(obj).__name__} as a state-space system ({exc}); "
                               "expected a proper system", key=name) from None
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys_ss.A, sys_ss.B, sys_ss.C, sys_ss.D))
    if A.size:  # diagonal similarity balancing: a companion-form realisation loses up to 1e-6 of its response
        import scipy.linalg  # scipy.linalg takes ~0.4 s to import: loaded when a system is realised

        _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        A, B, C = A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]
    return A, B, C, D, dt


def _sampling_period(obj, name) -> float | None:
    dt = obj.dt
    if dt is True:
        raise StageConfigError("received a discrete system with unspecified sampling period (dt=True); "
                               "expected a numeric dt [s]", key=name)
    return None if not dt else float(dt)


def _lti_zeros(A, B, C, D) -> np.ndarray:
    """Finite zeros of a SISO state-space system (Rosenbrock pencil, no polynomial formed)."""
    n = A.shape[0]
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    import scipy.linalg  # scipy.linalg takes ~0.4 s to import: loaded when zeros are computed

    with np.errstate(all="ignore"):
        z = scipy.linalg.eigvals(M, N)
    return z[np.isfinite(z) & (np.abs(z) < 1e12)]


def lti_zpk(obj, name: str = "sys"):
    """Zeros, poles, gain and sampling period of a SISO python-control system.

    A transfer function gives the roots of its polynomials; a state-space
    system its eigenvalues and the finite eigenvalues of its Rosenbrock pencil
    (no polynomial is formed), the gain matched to the response at one point.

    Returns
    -------
    z, p : ndarray of complex
        Zeros and poles (s-plane, or z-plane when discrete).
    k : float
        Gain of ``k prod(x - z) / prod(x - p)``.
    dt : float or None
        Sampling period [s] (None: continuous).
    """
    if not is_lti(obj):
        raise StageConfigError(f"expected a python-control StateSpace or TransferFunction, received "
                               f"{type(obj).__name__}", key=name)
    if (obj.noutputs, obj.ninputs) != (1, 1):
        raise StageConfigError(f"expected a SISO system, received {obj.noutputs} outputs x {obj.ninputs} inputs",
                               key=name)
    ct = _control_module()
    if isinstance(obj, ct.TransferFunction):
        num = np.trim_zeros(np.asarray(obj.num[0][0], float), "f")
        den = np.trim_zeros(np.asarray(obj.den[0][0], float), "f")
        if num.size == 0:
            num = np.array([0.0])
        return (np.roots(num).astype(complex), np.roots(den).astype(complex), float(num[0] / den[0]),
                _sampling_period(obj, name))
    A, B, C, D, dt = _lti_matrices(obj, name)
    p = np.linalg.eigvals(A).astype(complex) if A.size else np.zeros(0, complex)
    z = _lti_zeros(A, B, C, D).astype(complex) if A.size else np.zeros(0, complex)
    scale = 1.0 + float(np.max(np.abs(np.r_[p, z]), initial=0.0))
    x0 = scale * np.exp(0.3j) if dt is None else 1.5 * scale * np.exp(0.3j)
    H0 = complex(_ss_eval(A, B, C, D, [x0])[0, 0, 0])
    ratio = np.prod((x0 - p[: z.size]) / (x0 - z)) * np.prod(x0 - p[z.size:])
    return z, p, float((H0 * ratio).real), dt


def _tf_model(obj):
    """Evaluator ``x -> (nx, p, m)``, roots and ``L(s -> inf)`` of a transfer function (its own polynomials)."""
    nums = [[np.trim_zeros(np.asarray(obj.num[i][j], float), "f") for j in range(obj.ninputs)]
            for i in range(obj.noutputs)]
    dens = [[np.trim_zeros(np.asarray(obj.den[i][j], float), "f") for j in range(obj.ninputs)]
            for i in range(obj.noutputs)]
    if any(n.size > d.size for rn, rd in zip(nums, dens) for n, d in zip(rn, rd)):
        raise StageConfigError("received an improper transfer function (numerator degree above the "
                               "denominator's); expected a proper system", key="loop")

    def ev(x):
        out = np.empty((x.size, obj.noutputs, obj.ninputs), dtype=complex)
        with np.errstate(all="ignore"):
            for i in range(obj.noutputs):
                for j in range(obj.ninputs):
                    out[:, i, j] = np.polyval(nums[i][j], x) / np.polyval(dens[i][j], x)
        return out

    roots = [np.roots(q) for row in nums + dens for q in row if q.size > 1]
    inf = np.array([[n[0] / d[0] if n.size == d.size and n.size else 0.0 for n, d in zip(rn, rd)]
                    for rn, rd in zip(nums, dens)], dtype=complex)
    return ev, roots, inf, (_polyval_rounding(nums[0][0], dens[0][0]) if obj.ninputs == obj.noutputs == 1 else None)


def _polyval_rounding(num: np.ndarray, den: np.ndarray) -> Callable:
    """Relative rounding error of ``num(x) / den(x)`` evaluated by Horner's rule, ``x -> [-]``.

    ``eps (sum |a_k| |x|^k / |a(x)| + sum |b_k| |x|^k / |b(x)|)``: large where the
    polynomials cancel, e.g. a discrete loop near ``z = 1`` with poles crowding it.
    """
    an, ad = np.abs(num), np.abs(den)

    def rel(x):
        r = np.abs(x)
        with np.errstate(all="ignore"):
            return np.finfo(float).eps * (np.polyval(an, r) / np.abs(np.polyval(num, x))
                                          + np.polyval(ad, r) / np.abs(np.polyval(den, x)))
    return rel


def _ss_model(obj, name):
    A, B, C, D, _ = _lti_matrices(obj, name)
    roots = [np.linalg.eigvals(A)] if A.size else []
    if (C.shape[0], B.shape[1]) == (1, 1):
        roots.append(_lti_zeros(A, B, C, D))
    elif A.size and C.shape[0] == B.shape[1]:  # closed-loop poles: where 1 + l_i has its zeros
        roots.append(np.linalg.eigvals(A - B @ np.linalg.solve(np.eye(C.shape[0]) + D, C)))
    return (lambda x: _ss_eval(A, B, C, D, x)), roots, D.astype(complex), None


def _lti_response(obj, fs, name, channel) -> Response:
    dt = _sampling_period(obj, name)
    if dt is not None:
        if fs is not None and not math.isclose(dt, 1.0 / fs, rel_tol=1e-9):
            raise StageConfigError(f"received a discrete system with dt = {dt!r} s and fs = {fs!r} Hz; expected "
                                   "dt = 1/fs", key=name)
        fs = 1.0 / dt
    elif fs is not None:
        raise StageConfigError(f"received fs = {fs!r} Hz with a continuous system; expected a discrete system "
                               "(dt = 1/fs) or no fs", key=name)
    p, m = obj.noutputs, obj.ninputs
    mimo = (p, m) != (1, 1)
    if mimo and (p != m or channel is None):
        raise StageConfigError(f"expected a SISO system, or a square MIMO loop with a channel, received "
                               f"{p} outputs x {m} inputs", key=name)
    ev, roots, at_inf, rounding = _tf_model(obj) if _is_control(obj, "TransferFunction") else _ss_model(obj, name)

    def point(f):
        f = np.asarray(f, dtype=float)
        G = ev(2j * np.pi * f if dt is None else np.exp(2j * np.pi * f * dt))
        return G[:, 0, 0] if not mimo else _loop_at_a_time(G, channel)

    func = lambda f: point(np.atleast_1d(f)).reshape(np.shape(f))  # noqa: E731
    fz, zeta = root_features(np.concatenate(roots) if roots else np.zeros(0), dt)
    dc = _probe(func, 0.0)
    if dt is not None:
        top = _probe(func, 0.5 * fs)
    else:  # s -> inf
        top = complex(_loop_at_a_time(at_inf[None], channel)[0]) if mimo else complex(at_inf[0, 0])
    if rounding is not None:
        rounding = (lambda f, r=rounding: r(2j * np.pi * f if dt is None else np.exp(2j * np.pi * f * dt)))
        # a value without a correct digit (an integrator at z = 1 evaluated as a huge number of either sign)
        # is unknown, not a phase crossover
        ends = [0.0] + ([0.5 * fs] if dt is not None else [])
        with np.errstate(all="ignore"):
            bad = [not float(rounding(np.array([e]))[0]) < UNRELIABLE for e in ends]
        dc = complex(math.nan, math.nan) if bad[0] else dc
        top = complex(math.nan, math.nan) if dt is not None and bad[1] else top
    return Response(func, "lti", fs=fs, features_hz=fz, dampings=zeta, dc=dc, top=top, rounding=rounding)


def _loop_at_a_time(G, channel) -> np.ndarray:
    """Return ratio of loop ``channel`` with the others closed: ``1/[(I + L)^-1]_ii - 1``."""
    p = G.shape[1]
    with np.errstate(all="ignore"):
        S = np.linalg.inv(np.eye(p) + G)
        return 1.0 / S[:, channel, channel] - 1.0


def _check_channel(channel, p, name):
    if channel is None:
        return None
    if not (isinstance(channel, (int, np.integer)) and 0 <= channel < p):
        raise StageConfigError(f"expected a channel index in 0..{p - 1}, received {channel!r}", key="channel")
    return int(channel)


def read_response(obj, fs: float | None = None, *, channel: int | None = None, name: str = "loop",
                  min_points: int = 2, interpolation: str | None = None) -> Response:
    """Read a loop or plant from any supported input.

    Parameters
    ----------
    obj : callable, (f_hz, H), FRD, control.StateSpace, control.TransferFunction or control.FRD
        See the module docstring. ``(f_hz, H)`` may hold a MIMO response of
        shape ``(p, p, nf)``.
    fs : float, optional
        Sampling frequency [Hz] of a discrete loop given as callable or data;
        for a discrete python-control system it must equal ``1/dt`` (taken from
        ``dt`` when omitted).
    channel : int, optional
        For a square MIMO loop: the channel read one loop at a time.
    name : str
        Key named in error messages.
    min_points : int
        Least number of data points accepted.
    interpolation : {"log-polar", "re-im"}, optional
        How data are interpolated (default ``"log-polar"``; see
        :class:`FrdInterpolant`). Only for data.

    Returns
    -------
    Response

    Raises
    ------
    StageConfigError
        Anything else; bad data; MIMO without ``channel``; ``fs`` not matching
        a discrete system's ``dt``; ``interpolation`` for a loop that is not
        data (or data read with another interpolation).
    """
    if interpolation is not None:
        _interpolation_name(interpolation)
    resp = _read(obj, fs, channel, name, min_points, interpolation)
    if interpolation is not None and resp.interpolation != INTERPOLATIONS[interpolation]:
        raise StageConfigError(f"received interpolation={interpolation!r} for a loop evaluated "
                               f"{'exactly' if resp.kind != 'data' else 'with ' + repr(resp.interpolation)}; "
                               "expected frequency-response data", key="interpolation")
    return resp


def _read(obj, fs, channel, name, min_points, interpolation) -> Response:
    if fs is not None:
        fs = float(fs)
        if not (math.isfinite(fs) and fs > 0):
            raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
    if isinstance(obj, Response):
        if fs is not None and (obj.fs is None or not math.isclose(fs, obj.fs, rel_tol=1e-12)):
            raise StageConfigError(f"received fs = {fs!r} Hz for a response sampled at {obj.fs!r} Hz", key="fs")
        return obj
    if is_lti(obj):
        if (obj.noutputs, obj.ninputs) != (1, 1):
            channel = _check_channel(channel, obj.noutputs, name)
        return _lti_response(obj, fs, name, channel)
    data = frd_arrays(obj, name)
    if data is not None:
        f, H = data
        dt = getattr(obj, "dt", None) if not isinstance(obj, tuple) else None
        if fs is None and dt and dt is not True:  # sampled-data measurement: analysed up to its Nyquist
            fs = 1.0 / float(dt)
        if H.ndim == 3:
            if H.shape[0] != H.shape[1] or H.shape[2] != f.size:
                raise StageConfigError(f"expected a square MIMO response (p, p, nf) with nf = {f.size}, "
                                       f"received shape {H.shape}", key=name)
            ch = _check_channel(channel, H.shape[0], name)
            if ch is None:
                raise StageConfigError(f"received a {H.shape[0]} x {H.shape[1]} MIMO response; expected SISO "
                                       "data or a channel for the loop-at-a-time analysis", key=name)
            H = _loop_at_a_time(np.moveaxis(H, 2, 0), ch)
        return _data_response(f, H, fs, name, min_points, interpolation or "log-polar")
    if type(obj).__module__.split(".")[0] == "control":  # callable, but not as f_hz -> L (e.g. an I/O system)
        raise StageConfigError(f"expected a python-control StateSpace, TransferFunction or FrequencyResponseData, "
                               f"received {type(obj).__name__}; convert it with control.ss()", key=name)
    if callable(obj):
        func = lambda f, g=obj: _call_loop(g, f, name)  # noqa: E731
        return Response(func, "callable", fs=fs,
                        dc=_probe(func, 0.0), top=_probe(func, 0.5 * fs) if fs is not None else complex(math.nan,
                                                                                                        math.nan))
    raise StageConfigError(
        "expected a callable f_hz -> complex, frequency-response data (f_hz, H), a stagelab.linear.frd.FRD or a "
        f"python-control StateSpace/TransferFunction/FrequencyResponseData, received {type(obj).__name__}",
        key=name,
    )
