"""python-control interop: controllers as ``TransferFunction``/``StateSpace``.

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

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.control.cascade import Controller, DiscreteController
from stagelab.control.notch import Notch
from stagelab.control.pid import PID
from stagelab.control.sos import as_sos

__all__ = ["to_control", "sos_to_control"]


def _section_tf(row, dt):
    import control as ct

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
    import control as ct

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
    from stagelab.control.sos import freqresp_continuous, freqresp_discrete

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
        import warnings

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
        from stagelab.control.sos import tustin

        return sos_to_control(tustin(sos, 1.0 / dt, [obj.f0]), dt, form)
    if isinstance(obj, Controller):
        if dt is None:
            return sos_to_control(obj.sos(), None, form)
        d = obj.discretize(1.0 / dt, delay=delay)
        return sos_to_control(d.sos, d.dt, form)
    return sos_to_control(obj, dt, form)
