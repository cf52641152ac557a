"""PID controller with filtered derivative, [Pechgraber2025] Eq. (31).

The controller is written in the parallel form of the paper,

.. math::

    C_{pid}(s) = k_p + \\frac{k_I}{s} + \\frac{k_d s}{1 + s T_t},

and is kept as one continuous second-order section (SOS row
``[b0, b1, b2, a0, a1, a2]``, coefficients of :math:`s^2, s, 1`)::

    C_pid(s) = ((kp*Tt + kd) s^2 + (kp + kI*Tt) s + kI) / (Tt s^2 + s)

Units: for a unit-mass decoupled channel (input force per unit modal mass,
output modal coordinate) the gains are in [1/s^2], [1/s^3] and [1/s]; in
general ``kp`` is [output unit / input unit], ``ki`` that per second and
``kd`` that times a second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["PID"]


def _check_finite(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise StageConfigError(f"expected a real number, received {value!r}", key=name) from None
    if not math.isfinite(v):
        raise StageConfigError(f"expected a finite number, received {v!r}", key=name)
    if positive and not v > 0.0:
        raise StageConfigError(f"expected a positive number, received {v!r}", key=name)
    if nonnegative and v < 0.0:
        raise StageConfigError(
            f"expected a non-negative number (gains of Eq. (31) are >= 0), received {v!r}", key=name
        )
    return v


@dataclass(frozen=True)
class PID:
    """PID with first-order filtered derivative, [Pechgraber2025] Eq. (31).

    All gains are in the units of the loop they close (force per length for a
    position loop).

    Parameters
    ----------
    kp : float
        Proportional gain :math:`k_p` [out/in], >= 0.
    ki : float
        Integral gain :math:`k_{I}` [out/(in s)], >= 0.
    kd : float
        Derivative gain :math:`k_d` [out s/in], >= 0.
    tf : float
        Derivative filter time constant :math:`T_t` [s]; > 0 when ``kd > 0``
        (otherwise the controller is improper), may be 0 for a PI controller.

    Notes
    -----
    ``ti = kp/ki`` [s] and ``td = kd/kp`` [s] (standard-form time constants)
    are available as properties; :meth:`from_standard` builds the controller
    from them.
    """

    kp: float
    ki: float
    kd: float
    tf: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _check_finite(f"pid.{name}", getattr(self, name), nonnegative=True))
        object.__setattr__(self, "tf", _check_finite("pid.tf", self.tf, nonnegative=True))
        if self.kd > 0.0 and self.tf == 0.0:
            raise StageConfigError(
                f"derivative gain kd = {self.kd:g} needs a filter time constant tf > 0 "
                "(Eq. (31) with Tt = 0 is improper); received tf = 0",
                key="pid.tf",
            )
        if self.kp == 0.0 and self.ki == 0.0 and self.kd == 0.0:
            raise StageConfigError("received kp = ki = kd = 0; expected at least one positive gain", key="pid")

    # ------------------------------------------------------------------ forms
    @classmethod
    def from_standard(cls, kp: float, ti: float, td: float, tf: float) -> "PID":
        """Build from the standard form ``kp (1 + 1/(ti s) + td s/(1 + tf s))``.

        Parameters
        ----------
        kp : float
            Proportional gain [out/in].
        ti : float
            Integral time [s]; ``math.inf`` for no integral action.
        td : float
            Derivative time [s].
        tf : float
            Derivative filter time constant [s].
        """
        ti = _check_finite("pid.ti", ti, positive=True) if math.isfinite(float(ti)) else math.inf
        return cls(kp=kp, ki=0.0 if math.isinf(ti) else kp / ti, kd=kp * td, tf=tf)

    @property
    def ti(self) -> float:
        """Integral time ``kp/ki`` [s] (inf without integral action)."""
        return math.inf if self.ki == 0.0 else self.kp / self.ki

    @property
    def td(self) -> float:
        """Derivative time ``kd/kp`` [s] (inf for kp = 0)."""
        return math.inf if self.kp == 0.0 else self.kd / self.kp

    # ------------------------------------------------------------ transfer fn
    def sos(self) -> np.ndarray:
        """Continuous second-order section of Eq. (31).

        Returns
        -------
        ndarray, shape (1, 6)
            ``[b0, b1, b2, a0, a1, a2]`` with ``C(s) = (b0 s^2 + b1 s + b2) /
            (a0 s^2 + a1 s + a2)``.
        """
        kp, ki, kd, tf = self.kp, self.ki, self.kd, self.tf
        if ki == 0.0:
            # no integrator: cancel the common factor s of Eq. (31)
            row = [0.0, kp * tf + kd, kp, 0.0, tf, 1.0]
        else:
            # [Pechgraber2025] Eq. (31) over the common denominator s (1 + s Tt)
            row = [kp * tf + kd, kp + ki * tf, ki, tf, 1.0, 0.0]
        return np.array([row], dtype=float)

    def frequency_response(self, f_hz) -> np.ndarray:
        """Complex response ``C(j 2 pi f)`` of Eq. (31) at ``f_hz`` [Hz]."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.kp + self.ki / s
            if self.kd:
                out = out + self.kd * s / (1.0 + s * self.tf)  # [Pechgraber2025] Eq. (31)
        return out
