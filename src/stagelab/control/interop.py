"""python-control interop, both ways: controllers as ``TransferFunction``/``StateSpace`` and back.

The state-space form is built as a series connection of one realisation per
second-order section, so no high-order polynomial is ever formed; the
transfer-function form multiplies the sections out and is meant for
low-order controllers and display: its frequency response is checked against
the sections' and a ``RuntimeWarning`` says when the polynomial has lost the
digits (Table 1's discrete controller at 10 kHz: a 31st-order polynomial in z
whose response is wrong by a factor of hundreds). ``form="sections"`` gives
one ``TransferFunction`` per section instead.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from stagelab.errors import ModelError, StageConfigError
from stagelab.control.cascade import Controller, DiscreteController
from stagelab.control.loopdata import lti_zpk, root_features
from stagelab.control.notch import Notch
from stagelab.control.pid import PID
from stagelab.control.sos import as_sos, freqresp_continuous, freqresp_discrete, tustin

__all__ = ["to_control", "sos_to_control", "from_control"]


def _section_tf(row, dt):
    import control as ct  # python-control imports matplotlib: keep it off the import path

    b, a = np.asarray(row[:3]), np.asarray(row[3:])
    if dt is None:
        # continuous: coefficients of s^2, s, 1; strip leading zeros jointly
        while len(b) > 1 and len(a) > 1 and b[0] == 0.0 and a[0] == 0.0:
            b, a = b[1:], a[1:]
        return ct.tf(b, a)
    # discrete in z^-1: multiply by z^2 -> same coefficient list in z; strip common roots at z = 0
    # (trailing zeros of both), so the delay z^-1 = z / z^2 is realised with one state
    while len(b) > 1 and len(a) > 1 and b[-1] == 0.0 and a[-1] == 0.0:
        b, a = b[:-1], a[:-1]
    return ct.tf(b, a, dt)


def sos_to_control(sos, dt=None, form: str = "ss"):
    """SOS cascade -> python-control system.

    Parameters
    ----------
    sos : array_like, shape (n, 6)
        Continuous (``dt=None``) or discrete sections.
    dt : float, optional
        Sampling period [s] for discrete sections.
    form : {"ss", "tf", "sections"}
        ``"ss"``: series of per-section state-space realisations (robust);
        ``"tf"``: product polynomial (fragile for many sections; warns when
        its response departs from the sections' by more than 1e-6);
        ``"sections"``: list of one ``TransferFunction`` per section.
    """
    import control as ct  # python-control imports matplotlib: keep it off the import path

    sos = as_sos(sos, discrete=dt is not None)
    if form not in ("ss", "tf", "sections"):
        raise StageConfigError(f"expected form 'ss', 'tf' or 'sections', received {form!r}", key="form")
    if form == "sections":
        return [_section_tf(row, dt) for row in sos]
    sys = None
    for row in sos:
        sec = _section_tf(row, dt)
        if form == "ss":
            sec = ct.tf2ss(sec)
        sys = sec if sys is None else ct.series(sys, sec)
    if form == "ss" and not isinstance(sys, ct.StateSpace):
        sys = ct.ss(sys)
    if form == "tf" and sos.shape[0] > 1:
        _check_tf(sys, sos, dt)
    return sys


def _check_tf(sys, sos, dt) -> None:
    """Warn when the multiplied-out transfer function no longer reproduces the sections."""
    if dt is None:
        w_top = max(1.0, float(np.max(np.sqrt(np.abs(np.r_[sos[:, 2] / np.where(sos[:, 0] == 0, 1, sos[:, 0]),
                                                            sos[:, 5] / np.where(sos[:, 3] == 0, 1, sos[:, 3])])))))
        f = np.geomspace(1e-3, 10.0 * w_top / (2 * np.pi), 400)
        ref = freqresp_continuous(sos, f)
        got = np.asarray(sys(2j * np.pi * f)).ravel()
    else:
        f = np.geomspace(1e-3, 0.5 / dt * (1 - 1e-6), 400)
        ref = freqresp_discrete(sos, f, 1.0 / dt)
        got = np.asarray(sys(np.exp(2j * np.pi * f * dt))).ravel()
    with np.errstate(divide="ignore", invalid="ignore"):
        err = float(np.nanmax(np.abs(got / ref - 1.0)))
    if not err < 1e-6:
        warnings.warn(
            f"the {sos.shape[0]}-section cascade multiplied out into one transfer function is inaccurate "
            f"(relative response error {err:.2g}); use form='ss' (or 'sections') for computation",
            RuntimeWarning,
            stacklevel=3,
        )


def to_control(obj, dt: float | None = None, form: str = "ss", *, delay: bool = False):
    """A python-control system of a controller.

    Parameters
    ----------
    obj : PID, Notch, Controller, DiscreteController or ndarray
        The controller (continuous SOS arrays with ``dt=None``).
    dt : float, optional
        Sampling period [s]. A continuous controller is discretised first
        (:meth:`Controller.discretize`, Tustin with notch pre-warping).
    form : {"ss", "tf", "sections"}
        State space (default), transfer function (warns when inaccurate) or a
        list of per-section transfer functions.
    delay : bool
        With ``dt``: append the one-sample computation delay.

    Returns
    -------
    control.StateSpace or control.TransferFunction
    """
    if isinstance(obj, DiscreteController):
        return sos_to_control(obj.sos, obj.dt, form)
    if isinstance(obj, (PID, Notch)):
        obj = Controller(obj, ()) if isinstance(obj, PID) else obj
    if isinstance(obj, Notch):
        sos = obj.sos()
        if dt is None:
            return sos_to_control(sos, None, form)
        return sos_to_control(tustin(sos, 1.0 / dt, [obj.f0]), dt, form)
    if isinstance(obj, Controller):
        if dt is None:
            return sos_to_control(obj.sos(), None, form)
        d = obj.discretize(1.0 / dt, delay=delay)
        return sos_to_control(d.sos, d.dt, form)
    return sos_to_control(obj, dt, form)


# ------------------------------------------------------------ from python-control
def _pairs(roots, tol=1e-9):
    """Split roots into complex pairs (upper member, sorted by |r|) and reals (sorted by |r|)."""
    r = np.asarray(roots, dtype=complex)
    scale = np.maximum(1.0, np.abs(r))
    cplx = r[r.imag > tol * scale]
    real = np.sort_complex(r[np.abs(r.imag) <= tol * scale].real.astype(complex))
    return sorted(cplx, key=abs), sorted(real.real, key=abs)


def _group(z, p):
    """Sections as (zeros, poles) lists: each complex pole pair with the nearest zeros, then the real poles."""
    zc, zr = _pairs(z)
    pc, pr = _pairs(p)
    zc, zr = list(zc), list(zr)
    out = []

    def take_zeros(target, n):
        got = []
        while len(got) < n and (zc or zr):
            if n - len(got) >= 2 and zc:
                c = zc.pop(int(np.argmin([abs(math.log(abs(c) / target)) for c in zc])))
                got += [c, np.conj(c)]
                continue
            if not zr:
                break
            got.append(zr.pop(int(np.argmin([abs(abs(x) - target) for x in zr]))))
        return got

    for c in pc:
        out.append((take_zeros(abs(c), 2), [c, np.conj(c)]))
    for i in range(0, len(pr), 2):
        poles = pr[i:i + 2]
        out.append((take_zeros(abs(poles[0]) if poles[0] != 0 else 1.0, len(poles)), poles))
    if zc or zr:  # more zeros than any pairing can place (only for improper systems, refused before)
        raise ModelError(f"{len(zc) * 2 + len(zr)} zero(s) left without poles; expected a proper system")
    return out or [([], [])]


def _rows(z, p, k, discrete: bool) -> np.ndarray:
    rows = []
    for zs, ps in _group(z, p):
        num = np.real(np.poly(zs)) if zs else np.array([1.0])
        den = np.real(np.poly(ps)) if ps else np.array([1.0])
        if discrete:  # (z-polynomials) / z^deg(den): coefficients in z^-1, numerator aligned to the denominator
            num = np.r_[np.zeros(den.size - num.size), num]
            rows.append(np.r_[num, np.zeros(3 - num.size), den, np.zeros(3 - den.size)])
        else:
            rows.append(np.r_[np.zeros(3 - num.size), num, np.zeros(3 - den.size), den])
    sos = np.array(rows, dtype=float)
    sos[0, :3] *= k
    return sos


def _as_pid_notch(z, p, k) -> Controller:
    """Recognise ``PID(s) prod Notch(s)`` ([Pechgraber2025] Eq. (33)) in continuous zeros and poles."""
    pc, pr = _pairs(p)
    zc, zr = _pairs(z)
    zc = list(zc)
    notches = []
    for c in pc:
        w0 = abs(c)
        j = next((j for j, q in enumerate(zc) if abs(abs(q) / w0 - 1.0) < 1e-6), None)
        if j is None:
            raise ModelError(f"pole pair at {w0 / (2 * math.pi):g} Hz has no zero pair of the same natural "
                             "frequency; the system is not a PID with notches (Eq. (33)); use form='sos'")
        q = zc.pop(j)
        xi = -c.real / w0
        notches.append(Notch(f0=w0 / (2 * math.pi), depth=(-q.real / abs(q)) / xi, width=xi))
    rest_z = [q for q in zc for q in (q, np.conj(q))] + list(zr)
    scale = max([1.0] + [abs(x) for x in p])
    integ = [x for x in pr if abs(x) <= 1e-9 * scale]
    filt = [x for x in pr if abs(x) > 1e-9 * scale]
    if len(integ) > 1 or len(filt) > 1 or any(x > 0 for x in filt) or len(rest_z) > len(integ) + len(filt):
        raise ModelError(f"poles {np.round(pr, 6).tolist()} (besides the notch pairs) are not an integrator and "
                         "one filter pole; the system is not a PID with notches (Eq. (33)); use form='sos'")
    tf = -1.0 / filt[0] if filt else 0.0
    n = np.real(np.poly(rest_z)) * k * (tf if filt else 1.0)
    n = np.r_[np.zeros(3 - n.size), n]
    if integ and filt:
        ki = n[2]
        kp = n[1] - ki * tf
        kd = n[0] - kp * tf
    elif integ:
        ki, kp, kd = n[2], n[1], 0.0
    elif filt:
        ki, kp = 0.0, n[2]
        kd = n[1] - kp * tf
    else:
        ki, kp, kd = 0.0, n[2], 0.0
    return Controller(PID(kp=kp, ki=ki, kd=kd, tf=tf), tuple(notches))


def from_control(sys, *, form: str = "sos"):
    """A SISO python-control system as stagelab sections or controller.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        SISO, proper, continuous or discrete (numeric ``dt``).
    form : {"sos", "controller"}
        ``"sos"``: second-order sections, continuous (rows in s) or discrete
        (scipy's rows in z^-1); each complex pole pair gets the nearest zeros.
        ``"controller"``: a :class:`Controller` (PID of Eq. (31) and the notches
        of Eq. (32), recognised from the poles and zeros) for a continuous
        system, a :class:`DiscreteController` at ``fs = 1/dt`` for a discrete one.

    Returns
    -------
    ndarray, Controller or DiscreteController

    Raises
    ------
    StageConfigError
        Not a SISO python-control LTI system; unknown ``form``.
    ModelError
        Improper; ``form="controller"`` for a continuous system that is not a
        PID with notches; the result does not reproduce the system's response
        (relative error above 1e-6).
    """
    if form not in ("sos", "controller"):
        raise StageConfigError(f"expected form 'sos' or 'controller', received {form!r}", key="form")
    z, p, k, dt = lti_zpk(sys)
    if z.size > p.size:
        raise ModelError(f"the system is improper ({z.size} zeros, {p.size} poles); expected at most as many "
                         "zeros as poles")
    if dt is None and form == "controller":
        out = _as_pid_notch(z, p, k)
        sos = out.sos()
    else:
        sos = _rows(z, p, k, dt is not None)
        out = sos if form == "sos" else DiscreteController(sos, fs=1.0 / dt)
    _check_response(sys, sos, dt, z, p)
    return out


def _check_response(sys, sos, dt, z, p) -> None:
    """The sections must reproduce the system's response (relative error 1e-6)."""
    w = 2 * math.pi * root_features(np.r_[z, p], dt)[0]
    lo, hi = (float(w.min()) / 10, float(w.max()) * 10) if w.size else (1e-2, 1e2)
    if dt is not None:
        hi = min(hi, 0.99 * math.pi / dt)
        lo = min(lo, hi / 100)
    f = np.geomspace(lo, hi, 200) / (2 * math.pi)
    x = 2j * np.pi * f if dt is None else np.exp(2j * np.pi * f * dt)
    want = np.asarray(sys(x)).ravel()
    got = freqresp_continuous(sos, f) if dt is None else freqresp_discrete(sos, f, 1.0 / dt)
    with np.errstate(all="ignore"):
        err = float(np.nanmax(np.abs(got - want) / np.maximum(np.abs(want), 1e-300)))
    if not err < 1e-6:
        raise ModelError(f"the sections reproduce the system's response only to a relative error of {err:.2g}; "
                         "expected 1e-6 (the poles and zeros of this realisation are too ill-conditioned)")
