"""python-control interop: controllers as ``TransferFunction``/``StateSpace``.

The state-space form is built as a series connection of one realisation per
second-order section, so no high-order polynomial is ever formed; the
transfer-function form multiplies the sections out and is meant for
low-order controllers and display.
"""

from __future__ import annotations

import numpy as np

from ..errors import StageConfigError
from .cascade import Controller, DiscreteController
from .notch import Notch
from .pid import PID
from .sos import as_sos

__all__ = ["to_control", "sos_to_control"]


def _section_tf(row, dt):
    import control as ct

    b, a = np.asarray(row[:3]), np.asarray(row[3:])
    if dt is None:
        # continuous: coefficients of s^2, s, 1; strip leading zeros jointly
        while len(b) > 1 and len(a) > 1 and b[0] == 0.0 and a[0] == 0.0:
            b, a = b[1:], a[1:]
        return ct.tf(b, a)
    # discrete in z^-1: multiply by z^2 -> same coefficient list in z
    return ct.tf(b, a, dt)


def sos_to_control(sos, dt=None, form: str = "ss"):
    """SOS cascade -> python-control system.

    Parameters
    ----------
    sos : array_like, shape (n, 6)
        Continuous (``dt=None``) or discrete sections.
    dt : float, optional
        Sampling period [s] for discrete sections.
    form : {"ss", "tf"}
        ``"ss"``: series of per-section state-space realisations (robust);
        ``"tf"``: product polynomial (fragile for many sections).
    """
    import control as ct

    sos = as_sos(sos, discrete=dt is not None)
    if form not in ("ss", "tf"):
        raise StageConfigError(f"expected form 'ss' or 'tf', received {form!r}", key="form")
    sys = None
    for row in sos:
        sec = _section_tf(row, dt)
        if form == "ss":
            sec = ct.tf2ss(sec)
        sys = sec if sys is None else ct.series(sys, sec)
    if form == "ss" and not isinstance(sys, ct.StateSpace):
        sys = ct.ss(sys)
    return sys


def to_control(obj, dt: float | None = None, form: str = "ss", *, delay: bool = False):
    """A python-control system of a controller.

    Parameters
    ----------
    obj : PID, Notch, Controller, DiscreteController or ndarray
        The controller (continuous SOS arrays with ``dt=None``).
    dt : float, optional
        Sampling period [s]. A continuous controller is discretised first
        (:meth:`Controller.discretize`, Tustin with notch pre-warping).
    form : {"ss", "tf"}
        State space (default) or transfer function.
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
        from .sos import tustin

        return sos_to_control(tustin(sos, 1.0 / dt, [obj.f0]), dt, form)
    if isinstance(obj, Controller):
        if dt is None:
            return sos_to_control(obj.sos(), None, form)
        d = obj.discretize(1.0 / dt, delay=delay)
        return sos_to_control(d.sos, d.dt, form)
    return sos_to_control(obj, dt, form)
