"""PID + notch cascade, [Pechgraber2025] Eq. (33), continuous and discrete.

``C_pos(s) = C_pid(s) * prod_i C_n,i(s)`` (Eq. (33)) is held as second-order
sections: the PID section first, then one section per notch. Discretisation
is Tustin per section, the notches pre-warped at their centre frequency, the
PID section plain (or pre-warped at a chosen frequency, e.g. the crossover),
optionally followed by a one-sample computation delay ``z^-1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.control.notch import Notch
from stagelab.control.pid import PID
from stagelab.control.sos import as_sos, delay_section, freqresp_continuous, freqresp_discrete, tustin

__all__ = ["Controller", "DiscreteController"]


@dataclass(frozen=True)
class Controller:
    """Continuous position controller of [Pechgraber2025] Eq. (33).

    The PID in series with the notch filters, in the Laplace domain; the
    sampled-data form is :class:`DiscreteController`.

    Parameters
    ----------
    pid : PID
        PID of Eq. (31).
    notches : tuple of Notch
        Notch filters of Eq. (32), applied in series (order irrelevant in
        exact arithmetic; kept as given).
    """

    pid: PID
    notches: tuple[Notch, ...] = field(default=())

    def __post_init__(self) -> None:
        if not isinstance(self.pid, PID):
            raise StageConfigError(f"expected a PID, received {type(self.pid).__name__}", key="controller.pid")
        notches = tuple(self.notches)
        for i, n in enumerate(notches):
            if not isinstance(n, Notch):
                raise StageConfigError(
                    f"expected a Notch, received {type(n).__name__}", key=f"controller.notches[{i}]"
                )
        object.__setattr__(self, "notches", notches)

    def with_pid(self, pid: PID) -> "Controller":
        """Same notches, another PID."""
        return Controller(pid, self.notches)

    def sos(self) -> np.ndarray:
        """Continuous sections, shape (1 + n_notches, 6), PID first."""
        rows = [self.pid.sos()] + [n.sos() for n in self.notches]
        return np.vstack(rows)  # [Pechgraber2025] Eq. (33)

    def prewarp_hz(self, pid_prewarp_hz: float | None = None) -> np.ndarray:
        """Pre-warping frequency per section [Hz] (NaN = plain Tustin)."""
        first = np.nan if pid_prewarp_hz is None else float(pid_prewarp_hz)
        return np.array([first] + [n.f0 for n in self.notches], dtype=float)

    def frequency_response(self, f_hz) -> np.ndarray:
        """Complex response ``C_pos(j 2 pi f)`` at ``f_hz`` [Hz]."""
        return freqresp_continuous(self.sos(), f_hz)

    def notch_response(self, f_hz) -> np.ndarray:
        """Response of the notch chain alone (1 without notches)."""
        f = np.asarray(f_hz, dtype=float)
        out = np.ones(f.shape, dtype=complex)
        for n in self.notches:
            out = out * n.frequency_response(f)
        return out

    def discretize(
        self,
        fs: float,
        *,
        delay: bool = False,
        prewarp: bool = True,
        pid_prewarp_hz: float | None = None,
    ) -> "DiscreteController":
        """Tustin discretisation, per-section pre-warping.

        Parameters
        ----------
        fs : float
            Sampling frequency [Hz].
        delay : bool
            Append a one-sample computation delay ``z^-1``.
        prewarp : bool
            Pre-warp each notch at its centre frequency (default).
        pid_prewarp_hz : float, optional
            Pre-warp the PID section at this frequency [Hz] (plain Tustin if
            omitted).

        Raises
        ------
        StageConfigError
            If a notch lies at or above Nyquist (``fs/2``).
        """
        fs = float(fs)
        for i, n in enumerate(self.notches):
            if not n.f0 < 0.5 * fs:
                raise StageConfigError(
                    f"notch at {n.f0:g} Hz lies at or above Nyquist fs/2 = {0.5 * fs:g} Hz; "
                    "expected f0 < fs/2 (remove the notch or raise fs)",
                    key=f"controller.notches[{i}].f0",
                )
        fp = self.prewarp_hz(pid_prewarp_hz) if prewarp else None
        sos_d = tustin(self.sos(), fs, fp)
        if delay:
            sos_d = np.vstack([sos_d, delay_section()])
        return DiscreteController(sos=sos_d, fs=fs, delay=delay)


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """Discrete SOS cascade sampled at ``fs``.

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Discrete sections ``[b0, b1, b2, 1, a1, a2]``.
    fs : float
        Sampling frequency [Hz].
    delay : bool
        Whether the last section is the one-sample computation delay.
    """

    sos: np.ndarray
    fs: float
    delay: bool = False

    def __post_init__(self) -> None:
        sos = np.ascontiguousarray(as_sos(self.sos, discrete=True, name="sos"))
        sos.setflags(write=False)
        object.__setattr__(self, "sos", sos)
        fs = float(self.fs)
        if not (math.isfinite(fs) and fs > 0):
            raise StageConfigError(f"expected a positive sampling frequency [Hz], received {self.fs!r}", key="fs")
        object.__setattr__(self, "fs", fs)

    @property
    def dt(self) -> float:
        """Sampling period [s]."""
        return 1.0 / self.fs

    def frequency_response(self, f_hz) -> np.ndarray:
        """Complex response at ``z = exp(j 2 pi f / fs)``."""
        return freqresp_discrete(self.sos, f_hz, self.fs)

    def initial_state(self) -> np.ndarray:
        """Zero filter state, shape (n_sections, 2), for :func:`stagelab.control.sos_step`."""
        return np.zeros((self.sos.shape[0], 2))
