"""Loops of the dual-stage controller ([Pechgraber2025] Secs. 5.3, 6.1): margins, stability, Bode data.

Each channel loop is ``L_i = C_i G_ii`` with the diagonal channel ``G_ii`` of the plant in the
controller's coordinates (Eq. (27)); :class:`FixedController` freezes a controller once so that
its loops are evaluated cheaply on many plants. The MIMO checks close the loop on the full coupled
plant; :func:`bode_data` gives the frequency responses of Fig. 8.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from stagelab.control import loop_margins, to_control
from stagelab.dualstage.control.controller import DualStageControl, build_control
from stagelab.dualstage.control.modal import MODE_NAMES, ModalDecoupling, TransformedPlant, transformed_plant
from stagelab.dualstage.control.spec import REGIME_NAMES, ControllerSpec, stage_controller
from stagelab.errors import StageConfigError
from stagelab.linear.discretize import zoh

__all__ = [
    "LoopAnalysis",
    "FixedController",
    "closed_loop_poles",
    "mimo_closed_loop_poles",
    "analyze_loops",
    "channel_loop",
    "mimo_stable",
    "loop_table",
    "coupled_loop",
    "bode_data",
    "channel_plant",
    "sampled_response",
]


def _sampled_channel(md, i: int, fs: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` of channel ``i`` of ``md``, state ``[nu_i, nu_i']``, ZOH-sampled at ``fs`` [Hz] (continuous if None)."""
    A, B, _ = md.channel_ss(i)
    return (A, B) if fs is None else zoh(A, B, 1.0 / fs)


def channel_plant(md, i: int, fs: float | None) -> Callable[[Any], np.ndarray]:
    """Channel ``i`` of ``md`` (:class:`ModalDecoupling` or :class:`TransformedPlant`) as a callable of ``f_hz``:
    the diagonal channel of Eq. (27), ZOH-sampled at ``fs`` [Hz] if given (in the closed form of 2 states)."""
    if fs is None:
        return lambda f: md.channel_response(i, f)
    Ad, Bd = _sampled_channel(md, i, fs)
    (a11, a12), (a21, a22) = Ad.tolist()
    b1, b2 = Bd[:, 0].tolist()

    def response(f_hz):
        f = np.asarray(f_hz, dtype=float)
        one = f.size == 1
        z = cmath.exp(2j * math.pi * float(f.flat[0]) / fs) if one else np.exp(2j * np.pi * f / fs)
        out = ((z - a22) * b1 + a12 * b2) / ((z - a11) * (z - a22) - a12 * a21)  # [1 0] (z I - A_d)^-1 b_d
        return np.full(f.shape, out, dtype=complex) if one else out

    return response


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """Loop table per regime and channel, plus closed-loop stability.

    Attributes
    ----------
    margins : dict
        ``{regime: {channel: LoopMargins}}``.
    siso_stable : dict
        ``{regime: {channel: bool}}``, closed-loop poles of each SISO loop.
    mimo_stable : dict
        ``{regime: bool}``, closed-loop poles with the full coupled ``D'``.
    discrete : bool
        Sampled-data analysis (ZOH plant, discrete controller) at ``fs``.
    fs : float or None
    delay : bool
    """

    margins: dict
    siso_stable: dict
    mimo_stable: dict
    discrete: bool
    fs: float | None
    delay: bool

    @property
    def all_mimo_stable(self) -> bool:
        """Both regimes closed-loop stable with the full coupling."""
        return all(self.mimo_stable.values())

    def to_json(self) -> dict:
        """The loop table for machines, exactly
        ``{"stiction": {"yaw": {"crossover_hz", "phase_margin_deg", "gain_margin_db", "modulus_margin"},
        "pitch": {...}, "translation": {...}}, "sliding": {...}, "mimo_stable": bool}``.

        Values are floats, ``None`` where a margin does not exist (no crossover, infinite
        gain margin). ``mimo_stable`` is true when both regimes are closed-loop stable
        with the full coupled ``D'``. Per-loop SISO stability and the analysis settings
        are in :meth:`details`.
        """
        out: dict = {}
        for reg, chans in self.margins.items():
            out[reg] = {ch: m.summary() for ch, m in chans.items()}
        out["mimo_stable"] = self.all_mimo_stable
        return out

    def details(self) -> dict:
        """What :meth:`to_json` leaves out: SISO/MIMO stability per regime and the settings."""
        return {
            "siso_stable": {reg: {ch: bool(v) for ch, v in chans.items()} for reg, chans in self.siso_stable.items()},
            "mimo_stable_by_regime": {k: bool(v) for k, v in self.mimo_stable.items()},
            "discrete": self.discrete,
            "fs_hz": self.fs,
            "delay": self.delay,
        }

    def rows(self) -> list[dict]:
        """Flat rows for a printed table."""
        rows = []
        for reg, chans in self.margins.items():
            for ch, m in chans.items():
                rows.append({"regime": reg, "channel": ch, **m.summary(), "stable": bool(self.siso_stable[reg][ch])})
        return rows


def _ss_of(sys):
    return np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)


def _block_diag(blocks) -> np.ndarray:
    """The matrices ``blocks`` (each at least 2-D, as ``scipy.linalg.block_diag`` reads them) on a block diagonal."""
    blocks = [np.atleast_2d(np.asarray(b)) for b in blocks]
    out = np.zeros((sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)),
                   dtype=np.result_type(*blocks) if blocks else float)
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


def closed_loop_poles(A, B, C, controllers) -> np.ndarray:
    """Poles of the plant ``(A, B, C)`` in negative feedback with block-diagonal controllers.

    Parameters
    ----------
    A, B, C : ndarray
        Plant state space (no feedthrough), ``p`` inputs and outputs.
    controllers : sequence of (Ac, Bc, Cc, Dc)
        One SISO state space per channel (same time domain as the plant); gains so large that the closed loop
        is not finite are refused (key ``loop``).
    """
    Ac, Bc, Cc, Dc = (_block_diag([m[k] for m in controllers]) for k in range(4))
    Acl = np.block([[A - B @ Dc @ C, B @ Cc], [-Bc @ C, Ac]])  # u = -(Cc xc + Dc y), xc' = Ac xc - Bc y
    if not np.isfinite(Acl).all():
        raise StageConfigError("expected controller gains giving a finite closed loop, received gains whose "
                               "closed-loop state matrix overflows (inf or NaN)", key="loop")
    return np.linalg.eigvals(Acl)


def _sampled_plant(md, fs: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the coupled plant in nu (full ``D'``), ZOH-sampled at ``fs`` [Hz] if given."""
    A, B, C, _ = md.statespace()
    if fs is not None:
        A, B = zoh(A, B, 1.0 / fs)
    return A, B, C


def mimo_closed_loop_poles(md: ModalDecoupling, controllers, fs: float | None = None, delay: bool = False):
    """Closed-loop poles of the coupled decoupled plant (full ``D'``) with diagonal control ``f_dec = -C(nu)``.

    Continuous (``fs=None``) or sampled-data (ZOH plant, discrete controllers)."""
    systems = [to_control(c) if fs is None else to_control(c.discretize(fs, delay=delay)) for c in controllers]
    return closed_loop_poles(*_sampled_plant(md, fs), [_ss_of(s) for s in systems])


def _stable(poles, discrete: bool) -> bool:
    p = np.asarray(poles)
    return bool(np.all(np.abs(p) < 1.0 - 1e-12) if discrete else np.all(p.real < -1e-9 * np.maximum(1.0, np.abs(p))))


@dataclass(frozen=True, eq=False)
class FixedController:
    """A dual-stage controller frozen for evaluation: its transforms, and its channel controllers as arrays.

    What does not change between plants is computed once, so that the loop table of one
    controller is evaluated cheaply on many plants (:func:`analyze_loops`, the robustness run).

    Attributes
    ----------
    channels : tuple of str
        Channel names (yaw, pitch, translation).
    transforms : dict
        ``{regime: (T_m, T_f)}``: ``nu = T_m q_r``, ``f_r^e = T_f f_dec`` of the controller.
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
    def of(cls, ctrl: DualStageControl, *, discrete: bool = False, fs: float | None = None,
           delay: bool = False) -> "FixedController":
        """Freeze ``ctrl`` (its transforms and gains); discrete at ``fs`` [Hz], the controller's own if None."""
        fs = ctrl.fs if fs is None else fs
        transforms = {reg: (ctrl.regime(reg).U_inv, ctrl.regime(reg).force_transform) for reg in REGIME_NAMES}
        if discrete:
            dcs = [c.discretize(float(fs), delay=delay) for c in ctrl.controllers]
            return cls(tuple(ctrl.channels), transforms, tuple(d.sos for d in dcs),
                       tuple(_ss_of(to_control(d)) for d in dcs), float(fs), delay)
        return cls(tuple(ctrl.channels), transforms, tuple(c.sos() for c in ctrl.controllers),
                   tuple(_ss_of(to_control(c)) for c in ctrl.controllers), None, False)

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

    def plant(self, model) -> "ModalDecoupling | TransformedPlant":
        """The plant this controller sees on ``model`` (one regime; :func:`~stagelab.dualstage.control.modal.transformed_plant`)."""
        return transformed_plant(model, *self.transforms[model.regime])

    def loop(self, md, i: int):
        """Loop ``L_i(f) = C_i(f) P_ii(f)`` of channel ``i`` on the plant ``md`` as a callable of ``f_hz``."""
        P = channel_plant(md, i, self.fs)
        return lambda f: self.channel_response(i, f) * P(f)

    def analyze(self, md, *, f_range: tuple[float, float] = (0.1, 5000.0), n: int = 20000, siso: bool = True):
        """``({channel: LoopMargins}, {channel: SISO stable}, MIMO stable)`` on one regime's plant ``md``.

        Margins of each channel loop ``L_i = C_i / (M~_ii s^2 + D~_ii s + K~_ii)`` (the diagonal channel of
        Eq. (27)); MIMO stability with the full coupled plant and the diagonal controller. With
        ``siso=False`` the SISO closed-loop poles are skipped (the middle item is empty).
        """
        margins, stable = {}, {}
        for i, ch in enumerate(self.channels):
            margins[ch] = self.margins(md, i, f_range=f_range, n=n)
            if siso:
                stable[ch] = self.siso_stable(md, i)
        return margins, stable, self.mimo_stable(md)

    def margins(self, md, i: int, *, f_range: tuple[float, float] = (0.1, 5000.0), n: int = 20000):
        """:func:`stagelab.control.loop_margins` of channel ``i``'s loop on ``md`` (``f_range`` [Hz], ``n`` points)."""
        return loop_margins(self.loop(md, i), f_min=f_range[0], f_max=f_range[1], n=n, fs=self.fs)

    def siso_stable(self, md, i: int) -> bool:
        """Channel ``i``'s closed loop on the diagonal channel of ``md`` is stable."""
        a, b = _sampled_channel(md, i, self.fs)
        return _stable(closed_loop_poles(a, b, np.array([[1.0, 0.0]]), [self.ss[i]]), self.fs is not None)

    def mimo_stable(self, md) -> bool:
        """The closed loop with the full coupled plant ``md`` and the diagonal controller is stable."""
        return _stable(closed_loop_poles(*_sampled_plant(md, self.fs), self.ss), self.fs is not None)


def analyze_loops(
    ctrl: DualStageControl,
    *,
    discrete: bool = False,
    fs: float | None = None,
    delay: bool = False,
    f_range: tuple[float, float] = (0.1, 5000.0),
    n: int = 20000,
) -> LoopAnalysis:
    """Margins per channel and regime, SISO and MIMO closed-loop stability.

    Each channel loop is ``L_i = C_i G_ii`` with the diagonal channel ``G_ii`` of the plant in the
    controller's coordinates (``1/(s^2 + D'_ii s + omega_i^2)`` of Eq. (27) with its own transforms,
    ``1/(M~_ii s^2 + D~_ii s + K~_ii)`` with a fixed controller's); margins from frequency-response
    data (:func:`stagelab.control.loop_margins`) over ``f_range`` [Hz] on ``n`` starting points. With
    ``discrete=True`` the plant is ZOH-sampled and the controllers are the Tustin discretisations at
    ``fs`` [Hz] (the controller's own, ``ctrl.fs``, if None). MIMO stability uses the full coupled plant.
    """
    fixed = FixedController.of(ctrl, discrete=discrete, fs=fs, delay=delay)
    margins, siso, mimo = {}, {}, {}
    for reg in REGIME_NAMES:
        margins[reg], siso[reg], mimo[reg] = fixed.analyze(ctrl.regime(reg), f_range=f_range, n=n)
    return LoopAnalysis(margins, siso, mimo, discrete, fixed.fs, delay)


def channel_loop(ctrl: DualStageControl, regime: str, channel: str, fixed: FixedController, *,
                 f_range: tuple[float, float] = (0.1, 5000.0), n: int = 20000):
    """Margins and SISO closed-loop stability of one loop ``L_i = C_i G_ii`` (one row of :func:`analyze_loops`).

    Parameters
    ----------
    ctrl : DualStageControl
        Plant and controllers (:func:`build_control`).
    regime : {"stiction", "sliding"}
    channel : {"yaw", "pitch", "translation"}
    fixed : FixedController
        ``ctrl``'s controllers frozen once for all its loops (:meth:`FixedController.of`, continuous or sampled).
    f_range, n
        As :func:`analyze_loops` (``f_range`` [Hz]).

    Returns
    -------
    (LoopMargins, bool)
        :func:`stagelab.control.loop_margins` of the loop and whether its closed loop is stable.
    """
    if channel not in MODE_NAMES:
        raise StageConfigError(f"expected a channel {', '.join(MODE_NAMES)}, received {channel!r}", key="channel")
    md, i = ctrl.regime(regime), MODE_NAMES.index(channel)
    return fixed.margins(md, i, f_range=f_range, n=n), fixed.siso_stable(md, i)


def mimo_stable(ctrl: DualStageControl, regime: str, fixed: FixedController) -> bool:
    """Closed-loop stability of ``regime`` with the full coupled plant and ``fixed`` (as :func:`channel_loop`)."""
    return fixed.mimo_stable(ctrl.regime(regime))


def loop_table(stage, controller: ControllerSpec | None = None, *, discrete: bool = False, fs: float | None = None,
               delay: bool = False) -> LoopAnalysis:
    """The loop table of ``controller`` on the plant ``stage`` (:func:`build_control`, :func:`analyze_loops`).

    ``controller``: the stage's own ``[controller]`` if None
    (:func:`~stagelab.dualstage.control.spec.stage_controller`); a controller read
    with :func:`~stagelab.dualstage.control.spec.read_controller` keeps its own
    transforms and gains (no re-decoupling for ``stage``).
    """
    spec = stage_controller(stage) if controller is None else controller
    return analyze_loops(build_control(stage, spec), discrete=discrete, fs=fs, delay=delay)


def _coupled_response(md, f, fs: float | None) -> np.ndarray:
    """The full coupled plant in the controller's coordinates at ``f`` [Hz], shape (nf, 3, 3) (ZOH with ``fs``)."""
    if fs is None:
        return md.plant_matrix(f)
    return sampled_response(*_sampled_plant(md, fs), f, fs)


def sampled_response(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, f_hz, fs: float) -> np.ndarray:
    """``C (z I - A_d)^-1 B_d`` at ``z = exp(2 pi j f / fs)`` of a sampled state-space model, shape (nf, ny, nu).

    Parameters
    ----------
    Ad, Bd, C : ndarray
        The sampled model (``x[k+1] = A_d x[k] + B_d u[k]``, ``y = C x``).
    f_hz : array_like
        Frequencies [Hz].
    fs : float
        Sampling frequency [Hz].
    """
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) / fs)[:, None, None]
    return C @ np.linalg.solve(z * np.eye(Ad.shape[0]) - Ad, np.broadcast_to(Bd, (z.shape[0], *Bd.shape)))


def coupled_loop(ctrl: DualStageControl, *, discrete: bool = False, fs: float | None = None, delay: bool = False,
                 f_range: tuple[float, float] = (0.1, 5000.0), n: int = 6000) -> dict:
    """Margins of the coupled loop ``L = G C``: the full plant ``G`` (3 x 3, with its coupling) and the diagonal controller.

    Returns
    -------
    dict
        ``{regime: {"loop_at_a_time": {channel: margins}, "modulus_margin": float, "modulus_margin_hz": float}}``:
        each channel's loop broken at its measurement with the other two closed
        (:func:`stagelab.control.loop_margins` of the 3 x 3 loop data, the ``summary()`` keys), and the
        MIMO modulus margin ``1 / max_f sigma_max((I + L)^-1)`` [-] with its frequency [Hz].
    """
    from scipy import optimize  # scipy.optimize takes ~0.5 s to import: loaded when used
    fsd = float(ctrl.fs if fs is None else fs) if discrete else None
    f = np.geomspace(f_range[0], f_range[1] if fsd is None else min(f_range[1], 0.4999 * fsd), n)
    disc = None if fsd is None else [c.discretize(fsd, delay=delay) for c in ctrl.controllers]

    def loop(md, fr):
        Cf = np.array([c.frequency_response(fr) for c in (ctrl.controllers if disc is None else disc)])
        return _coupled_response(md, fr, fsd) * Cf.T[:, None, :]  # G @ diag(C)

    def sigma(md, fr):
        return np.linalg.svd(np.linalg.inv(np.eye(3) + loop(md, fr)), compute_uv=False)[:, 0]

    out = {}
    for reg in REGIME_NAMES:
        md = ctrl.regime(reg)
        smax = sigma(md, f)
        i = int(np.argmax(smax))
        lo, hi = np.log(f[max(i - 1, 0)]), np.log(f[min(i + 1, f.size - 1)])
        r = optimize.minimize_scalar(lambda x: -sigma(md, np.array([np.exp(x)]))[0], bounds=(lo, hi),
                                     method="bounded", options={"xatol": 1e-9})
        peak, f_peak = (-r.fun, float(np.exp(r.x))) if -r.fun > smax[i] else (smax[i], float(f[i]))
        margins = loop_margins((f, np.moveaxis(loop(md, f), 0, -1)), fs=fsd)
        out[reg] = {"loop_at_a_time": {ch: m.summary() for ch, m in zip(ctrl.channels, margins)},
                    "modulus_margin": float(1.0 / peak), "modulus_margin_hz": f_peak}
    return out


def bode_data(ctrl: DualStageControl, f_hz=None, *, discrete: bool = False, fs: float | None = None,
              delay: bool = False) -> dict:
    """Frequency responses for Bode plots (Fig. 8 style): plant, controller, loop.

    Returns
    -------
    dict
        ``{"f_hz": f, "discrete": bool, "fs_hz": fs or None, regime: {"G": (nf, 3, 3) coupled decoupled plant
        (continuous, Eq. (27)), "C": (3, nf), "L": (3, nf) diagonal loops}}``.
    """
    f = np.geomspace(1.0, 3000.0, 1500) if f_hz is None else np.asarray(f_hz, dtype=float)
    fsd = float(ctrl.fs if fs is None else fs) if discrete else None
    if fsd is not None:
        f = f[f < 0.5 * fsd]
    out: dict = {"f_hz": f, "discrete": discrete, "fs_hz": fsd, "channels": list(ctrl.channels)}
    for reg in ("stiction", "sliding"):
        md = ctrl.regime(reg)
        G = md.plant_matrix(f)
        C = np.empty((3, f.size), complex)
        L = np.empty((3, f.size), complex)
        for i, c in enumerate(ctrl.controllers):
            C[i] = c.discretize(fsd, delay=delay).frequency_response(f) if fsd else c.frequency_response(f)
            L[i] = C[i] * channel_plant(md, i, fsd)(f)
        out[reg] = {"G": G, "C": C, "L": L}
    return out

