"""A fixed controller on another plant: its own transforms and gains, no re-decoupling.

The controller of Fig. 7 ([Pechgraber2025] Eqs. (27), (33)) was designed on
one plant: it measures ``nu = T_m q_r`` (``T_m = U^-1`` of its design plant)
and applies ``f_r^e = T_f f_dec`` (``T_f = W_r^-1 U^-T``). On another plant
``M q'' + D q' + K q = W f`` (perturbed, identified, or the other friction
regime) those transforms are kept, so the plant the channel controllers see is

    M' nu'' + D' nu' + K' nu = f_dec,   X' = (W T_f)^-1 X T_m^-1  (X = M, D, K),

no longer diagonal nor of unit modal mass. On the design plant it is exactly
the decoupled plant of Eq. (27), ``(s^2 I + s D' + K_dec)^-1``.

:func:`fixed_plant` builds it for one regime, :func:`fixed_loops` evaluates
the loop table of a controller on it: margins of each channel loop
``L_i = C_i / (M'_ii s^2 + D'_ii s + K'_ii)`` (the diagonal channel of Eq. (27),
as in the nominal loop table), SISO and MIMO closed-loop stability (the full coupled plant with the
diagonal controller). :class:`FixedController` holds what does not change
between plants (the channel controllers as response arrays and state space),
so that many plants are evaluated against one controller cheaply.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from stagelab.control import loop_margins, to_control
from stagelab.dualstage.control.controller import LoopAnalysis, _stable
from stagelab.dualstage.control.modal import seen_through
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.linear.state_space import second_order_state_space

__all__ = ["FixedPlant", "FixedController", "fixed_plant", "fixed_loops", "closed_loop_poles"]

_REGIMES = ("stiction", "sliding")


@dataclass(frozen=True, eq=False)
class FixedPlant:
    """The plant a fixed controller sees in one regime, ``M' nu'' + D' nu' + K' nu = f_dec``.

    With the controller's transforms ``T_m``, ``T_f`` and the plant ``M q'' + D q' + K q = W f``,
    ``q = T_m^-1 nu`` gives ``X' = (W T_f)^-1 X T_m^-1`` for ``X = M, D, K`` ([Pechgraber2025]
    Eq. (27) without re-decoupling); on the design plant ``M' = I``, ``D' = U^T D U``,
    ``K' = U^T K U``.

    Attributes
    ----------
    regime : str
        ``"stiction"`` or ``"sliding"``.
    M, D, K : ndarray, shape (3, 3)
        ``M'`` [-], ``D'`` [1/s], ``K'`` [1/s^2] in the controller's modal coordinates.
    A, B, C : ndarray
        State space of ``x = [nu, nu']`` from ``f_dec`` to ``nu`` (ZOH-sampled with ``fs``).
    fs : float or None
        Sampling frequency [Hz] of a sampled plant; None for continuous.
    channels : tuple
        ``(A_i, b_i)`` of each diagonal channel, state ``[nu_i, nu_i']`` (ZOH-sampled with ``fs``).
    """

    regime: str
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    fs: float | None = None
    channels: tuple = ()

    def channel_response(self, i: int, f_hz) -> np.ndarray:
        """Decoupled channel ``1 / (M'_ii s^2 + D'_ii s + K'_ii)`` at ``f_hz`` [Hz] (ZOH-sampled with ``fs``)."""
        f = np.asarray(f_hz, dtype=float)
        one = f.size == 1
        s = 2j * math.pi * float(f.flat[0]) if one else 2j * np.pi * f
        if self.fs is None:
            m, d, k = float(self.M[i, i]), float(self.D[i, i]), float(self.K[i, i])
            out = 1.0 / ((m * s + d) * s + k)
        else:
            (a11, a12), (a21, a22) = self.channels[i][0].tolist()
            b1, b2 = self.channels[i][1][:, 0].tolist()
            z = cmath.exp(s / self.fs) if one else np.exp(s / self.fs)
            out = ((z - a22) * b1 + a12 * b2) / ((z - a11) * (z - a22) - a12 * a21)  # [1 0] (z I - A_d)^-1 b_d
        return np.full(f.shape, out, dtype=complex) if one else out

    def response(self, f_hz) -> np.ndarray:
        """Coupled plant ``(M' s^2 + D' s + K')^-1`` (continuous), shape (nf, 3, 3)."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))[:, None, None]
        return np.linalg.inv(s * s * self.M + s * self.D + self.K)


def fixed_plant(model, measure: np.ndarray, force: np.ndarray, fs: float | None = None) -> FixedPlant:
    """The plant seen through fixed transforms, [Pechgraber2025] Eq. (27) without re-decoupling.

    Parameters
    ----------
    model : LinearModel
        Reduced model ``M q'' + D q' + K q = W f`` of the plant (any parameters, one regime).
    measure : ndarray, shape (3, 3)
        The controller's measurement transform ``T_m`` (``nu = T_m q_r``; ``U^-1`` of its design plant).
    force : ndarray, shape (3, 3)
        The controller's force transform ``T_f`` (``f_r^e = T_f f_dec``; ``W_r^-1 U^-T``).
    fs : float, optional
        ZOH-sample the plant at this rate [Hz].
    """
    M, D, K = seen_through(model, measure, force)
    A, B = second_order_state_space(M, D, K, np.eye(3))
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    channels = [(np.array([[0.0, 1.0], [-K[i, i] / M[i, i], -D[i, i] / M[i, i]]]), np.array([[0.0], [1.0 / M[i, i]]]))
                for i in range(3)]
    if fs is not None:
        A, B = zoh(A, B, 1.0 / float(fs))
        channels = [zoh(a, b, 1.0 / float(fs)) for a, b in channels]
    return FixedPlant(str(model.regime), M, D, K, A, B, C, None if fs is None else float(fs), tuple(channels))


def _ss(sys) -> tuple[np.ndarray, ...]:
    return tuple(np.asarray(getattr(sys, k), dtype=float) for k in ("A", "B", "C", "D"))


def closed_loop_poles(A, B, C, controllers) -> np.ndarray:
    """Poles of the plant ``(A, B, C)`` in negative feedback with block-diagonal controllers.

    Parameters
    ----------
    A, B, C : ndarray
        Plant state space (no feedthrough), ``p`` inputs and outputs.
    controllers : sequence of (Ac, Bc, Cc, Dc)
        One SISO state space per channel (same time domain as the plant).
    """
    Ac, Bc, Cc, Dc = (scipy.linalg.block_diag(*[m[k] for m in controllers]) for k in range(4))
    Acl = np.block([[A - B @ Dc @ C, B @ Cc], [-Bc @ C, Ac]])  # u = -(Cc xc + Dc y), xc' = Ac xc - Bc y
    return np.linalg.eigvals(Acl)


@dataclass(frozen=True, eq=False)
class FixedController:
    """A dual-stage controller frozen for evaluation on many plants.

    Attributes
    ----------
    channels : tuple of str
        Channel names (yaw, pitch, translation).
    transforms : dict
        ``{regime: (T_m, T_f)}`` of the controller's design plant.
    sos : tuple of ndarray
        Channel controllers as SOS arrays (continuous, or discrete at ``fs``).
    ss : tuple of tuple
        Channel controllers as state space ``(A, B, C, D)``.
    fs : float or None
        Sampling frequency [Hz] of a discrete evaluation; None for continuous.
    delay : bool
        Discrete: the one-sample computation delay is part of each channel.
    """

    channels: tuple
    transforms: dict
    sos: tuple
    ss: tuple
    fs: float | None = None
    delay: bool = False

    @property
    def rows(self) -> tuple:
        """The sections of each channel as Python floats (for the point-by-point evaluation)."""
        cached = self.__dict__.get("_rows")
        if cached is None:
            cached = tuple(tuple(tuple(r) for r in s.tolist()) for s in self.sos)
            object.__setattr__(self, "_rows", cached)
        return cached

    @classmethod
    def of(cls, ctrl, *, discrete: bool = False, fs: float | None = None, delay: bool = False) -> "FixedController":
        """Freeze a :class:`~stagelab.dualstage.control.controller.DualStageControl` (its transforms and gains);
        discrete at ``fs`` [Hz], the controller's own if None."""
        fs = ctrl.fs if fs is None else fs
        transforms = {reg: (ctrl.regime(reg).U_inv, ctrl.regime(reg).force_transform) for reg in _REGIMES}
        if discrete:
            dcs = [c.discretize(float(fs), delay=delay) for c in ctrl.controllers]
            return cls(tuple(ctrl.channels), transforms, tuple(d.sos for d in dcs),
                       tuple(_ss(to_control(d)) for d in dcs), float(fs), delay)
        return cls(tuple(ctrl.channels), transforms, tuple(c.sos() for c in ctrl.controllers),
                   tuple(_ss(to_control(c)) for c in ctrl.controllers), None, False)

    def channel_response(self, i: int, f_hz) -> np.ndarray:
        """Controller ``C_i`` at ``f_hz`` [Hz]: the product of its sections.

        The same numbers as :func:`stagelab.control.freqresp_continuous` (or ``freqresp_discrete``)
        to round-off, without the per-call validation of the sections; a single frequency (the
        margin search refines point by point) is evaluated in plain complex arithmetic.
        """
        f = np.asarray(f_hz, dtype=float)
        if f.size == 1:
            return np.full(f.shape, self._point_response(i, float(f.flat[0])), dtype=complex)
        f = f[..., None]
        b0, b1, b2, a0, a1, a2 = self.sos[i].T
        if self.fs is None:
            x = 2j * np.pi * f  # s
            return np.prod(((b0 * x + b1) * x + b2) / ((a0 * x + a1) * x + a2), axis=-1)
        x = np.exp(-2j * np.pi * f / self.fs)  # z^-1
        return np.prod((b0 + (b1 + b2 * x) * x) / (a0 + (a1 + a2 * x) * x), axis=-1)

    def _point_response(self, i: int, f: float) -> complex:
        out = 1.0 + 0.0j
        if self.fs is None:
            x = 2j * math.pi * f
            for b0, b1, b2, a0, a1, a2 in self.rows[i]:
                out *= ((b0 * x + b1) * x + b2) / ((a0 * x + a1) * x + a2)
            return out
        x = cmath.exp(-2j * math.pi * f / self.fs)
        for b0, b1, b2, a0, a1, a2 in self.rows[i]:
            out *= (b0 + (b1 + b2 * x) * x) / (a0 + (a1 + a2 * x) * x)
        return out

    def plant(self, model) -> FixedPlant:
        """The plant this controller sees on ``model`` (one regime)."""
        Tm, Tf = self.transforms[model.regime]
        return fixed_plant(model, Tm, Tf, self.fs)

    def loop(self, plant: FixedPlant, i: int):
        """Loop ``L_i(f) = C_i(f) P_ii(f)`` of channel ``i`` as a callable of ``f_hz``."""
        return lambda f: self.channel_response(i, f) * plant.channel_response(i, f)

    def analyze(self, plant: FixedPlant, *, f_range: tuple[float, float] = (0.1, 5000.0), n: int = 20000,
                siso: bool = True):
        """``({channel: LoopMargins}, {channel: SISO stable}, MIMO stable)`` on one regime's plant.

        With ``siso=False`` the SISO closed-loop poles are skipped (the middle item is empty).
        """
        margins, stable = {}, {}
        discrete = self.fs is not None
        for i, ch in enumerate(self.channels):
            margins[ch] = loop_margins(self.loop(plant, i), f_min=f_range[0], f_max=f_range[1], n=n, fs=self.fs)
            if not siso:
                continue
            a, b = plant.channels[i]
            poles = closed_loop_poles(a, b, np.array([[1.0, 0.0]]), [self.ss[i]])
            stable[ch] = _stable(poles, discrete)
        mimo = _stable(closed_loop_poles(plant.A, plant.B, plant.C, self.ss), discrete)
        return margins, stable, mimo


def fixed_loops(ctrl, stage, *, discrete: bool = False, fs: float | None = None, delay: bool = False,
                f_range: tuple[float, float] = (0.1, 5000.0), n: int = 20000,
                cart_mass: bool = False) -> LoopAnalysis:
    """Loop table of a fixed controller on ``stage``: margins per regime and channel, SISO and MIMO stability.

    Parameters
    ----------
    ctrl : DualStageControl or FixedController
        The controller with its own transforms (not re-decoupled for ``stage``).
    stage : DualStage, str or Path
        The plant it runs on.
    discrete, fs, delay :
        Sampled-data loop (ZOH plant, Tustin controller) at ``fs`` [Hz] (the controller's own if None),
        optional one-sample delay.
    f_range, n :
        Starting frequency range [Hz] and grid points of the margin search.
    cart_mass : bool
        Sliding model with the cart masses.

    Returns
    -------
    LoopAnalysis
        The same table as :func:`~stagelab.dualstage.control.controller.analyze_loops`; on the
        controller's own design plant it equals that table.
    """
    fc = ctrl if isinstance(ctrl, FixedController) else FixedController.of(ctrl, discrete=discrete, fs=fs, delay=delay)
    margins, siso, mimo = {}, {}, {}
    for reg in _REGIMES:
        model = linear_model(stage, reg, cart_mass=cart_mass)
        margins[reg], siso[reg], mimo[reg] = fc.analyze(fc.plant(model), f_range=f_range, n=n)
    return LoopAnalysis(margins, siso, mimo, fc.fs is not None, fc.fs, fc.delay)
