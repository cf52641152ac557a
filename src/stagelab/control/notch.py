"""Notch filter, [Pechgraber2025] Eq. (32).

.. math::

    C_{n}(s) = \\frac{s^2 + 2 D \\xi \\omega_n s + \\omega_n^2}
                    {s^2 + 2 \\xi \\omega_n s + \\omega_n^2}

With :math:`x = (\\omega_n^2 - \\omega^2) / (2 \\xi \\omega_n \\omega)` the squared
magnitude is :math:`|C_n|^2 = (x^2 + D^2) / (x^2 + 1)`: 1 far from the notch,
:math:`D` at :math:`\\omega = \\omega_n` and :math:`(1 + D^2)/2` (-3 dB for
:math:`D \\to 0`) at :math:`x = \\pm 1`, i.e. at
:math:`\\omega = \\omega_n (\\sqrt{1 + \\xi^2} \\mp \\xi)`, a band of width
:math:`2 \\xi \\omega_n` whose geometric centre is :math:`\\omega_n`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.control.pid import _check_finite

__all__ = ["Notch"]


@dataclass(frozen=True)
class Notch:
    """Notch of [Pechgraber2025] Eq. (32).

    Parameters
    ----------
    f0 : float
        Notch frequency :math:`\\omega_{n}/(2\\pi)` [Hz], > 0.
    depth : float
        Damping coefficient :math:`D` [-]: the gain at ``f0`` (>= 0; < 1 for a
        notch).
    width : float
        Notch width parameter :math:`\\xi` [-], > 0; the band between the
        :math:`(1+D^2)/2`-power points is ``2 * width * f0`` wide [Hz].
    """

    f0: float
    depth: float
    width: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "f0", _check_finite("notch.f0", self.f0, positive=True))
        object.__setattr__(self, "depth", _check_finite("notch.depth", self.depth, nonnegative=True))
        object.__setattr__(self, "width", _check_finite("notch.width", self.width, positive=True))

    @property
    def w0(self) -> float:
        """Notch angular frequency [rad/s]."""
        return 2.0 * math.pi * self.f0

    @property
    def bandwidth_hz(self) -> float:
        """Width of the band where ``|C|^2 <= (1 + D^2)/2`` [Hz]: ``2 xi f0``."""
        return 2.0 * self.width * self.f0

    @property
    def band_edges_hz(self) -> tuple[float, float]:
        """Lower and upper edge where ``|C|^2 = (1 + D^2)/2`` [Hz]."""
        r = math.sqrt(1.0 + self.width**2)
        return (self.f0 * (r - self.width), self.f0 * (r + self.width))

    @property
    def depth_db(self) -> float:
        """Gain at the notch frequency [dB]."""
        return -math.inf if self.depth == 0 else 20.0 * math.log10(self.depth)

    def sos(self) -> np.ndarray:
        """Continuous second-order section ``[b0, b1, b2, a0, a1, a2]`` of Eq. (32)."""
        w0, d, xi = self.w0, self.depth, self.width
        # [Pechgraber2025] Eq. (32)
        return np.array([[1.0, 2.0 * d * xi * w0, w0 * w0, 1.0, 2.0 * xi * w0, w0 * w0]])

    def frequency_response(self, f_hz) -> np.ndarray:
        """Complex response ``C_n(j 2 pi f)`` at ``f_hz`` [Hz]."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        w0, d, xi = self.w0, self.depth, self.width
        return (s * s + 2 * d * xi * w0 * s + w0 * w0) / (s * s + 2 * xi * w0 * s + w0 * w0)  # Eq. (32)
