"""PID tuning for a target crossover and phase margin; automatic notch placement.

:func:`tune` is the loop-shaping rule behind MATLAB's ``pidtune(G, 'PIDF', wc,
opts)`` with a phase-margin target: the loop ``L = C_pid N P`` (notches
``N`` included) is made to cross 0 dB exactly at ``fc`` with exactly the
requested phase margin. The PID of [Pechgraber2025] Eq. (31) is placed in
its series ("tamed") form

.. math::

    C(s) = k \\left(1 + \\frac{\\omega_i}{s}\\right)
           \\frac{1 + s/\\omega_z}{1 + s/\\omega_p},
    \\qquad \\omega_z = \\omega_c / \\alpha, \\quad \\omega_p = \\alpha \\omega_c,
    \\quad \\omega_i = \\omega_c / r_i,

whose lead is centred on the crossover (largest lead for the least
high-frequency gain). The phase needed at :math:`\\omega_c` fixes
:math:`2\\arctan\\alpha - 90^\\circ - \\arctan(1/r_i)`, the loop gain fixes
:math:`k`. The series form is then rewritten exactly in the parallel form
of Eq. (31)::

    ki = k wi,   tf = 1/wp,   kp = k (1 + wi/wz) - ki tf,   kd = k/wz - kp tf

(all > 0 whenever ``wi < wz < wp``). For a discrete loop the continuous
design is corrected by a fixed-point iteration on the phase and gain the
discretisation (Tustin controller, ZOH plant, optional delay) adds at
``fc``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from stagelab.errors import ModelError, StageConfigError
from stagelab.control.cascade import Controller, DiscreteController
from stagelab.control.interop import to_control
from stagelab.control.loopdata import Response, is_lti, read_response, sos_features
from stagelab.control.margins import LoopMargins, loop_margins, nyquist_count
from stagelab.control.notch import Notch
from stagelab.control.pid import PID
from stagelab.control.sos import freqresp_discrete
from stagelab.linear.discretize import zoh

__all__ = ["TuningResult", "tune", "WorstCaseTuning", "tune_worst_case", "place_notches", "plant_response",
           "series_to_parallel"]


class _Tuned:
    """What every tuning result offers besides its fields."""

    @property
    def pid(self) -> PID:
        """The tuned PID (``controller.pid``)."""
        return self.controller.pid


@dataclass(frozen=True, eq=False)
class TuningResult(_Tuned):
    """Outcome of :func:`tune`.

    Attributes
    ----------
    controller : Controller
        The continuous controller (PID + the given notches).
    discrete : DiscreteController or None
        Its discretisation when ``fs`` was given.
    margins : LoopMargins
        Margins of the achieved loop (discrete loop when ``fs`` was given).
    fc_target, phase_margin_target : float
        The request [Hz], [deg].
    alpha : float
        Lead ratio ``wp/wc = wc/wz`` [-].
    """

    controller: Controller
    discrete: DiscreteController | None
    margins: LoopMargins
    fc_target: float
    phase_margin_target: float
    alpha: float


def series_to_parallel(k: float, wi: float, wz: float, wp: float) -> PID:
    """``k (1 + wi/s)(1 + s/wz)/(1 + s/wp)`` as the parallel PID of Eq. (31).

    Raises
    ------
    ModelError
        If the result would have a negative gain (needs ``wi < wp`` and
        ``wz < wp``).
    """
    tf = 1.0 / wp
    ki = k * wi
    kp = k * (1.0 + wi / wz) - ki * tf
    kd = k / wz - kp * tf  # = k (1/wz - tf)(1 - wi tf)
    if min(kp, ki, kd) < 0:
        raise ModelError(
            f"series PID (k={k:g}, wi={wi:g}, wz={wz:g}, wp={wp:g} rad/s) gives negative parallel gains "
            f"kp={kp:g}, ki={ki:g}, kd={kd:g}; expected wi < wz < wp"
        )
    return PID(kp=kp, ki=ki, kd=kd, tf=tf)


def plant_response(plant, fs: float | None = None, *, min_points: int = 16) -> Response:
    """A plant given as callable, FRD data or python-control system, as a callable ``f_hz -> P``.

    Read by :func:`stagelab.control.loopdata.read_response` (the reader the
    margins use). A continuous LTI plant is discretised with ZOH
    (:func:`stagelab.linear.zoh`) when ``fs`` is given; a discrete LTI plant
    must have ``dt == 1/fs``. A callable is used as is, and frequency-response
    data (``(f_hz, H)``, a :class:`stagelab.linear.frd.FRD` or a python-control
    ``FrequencyResponseData``) are interpolated by
    :class:`stagelab.control.loopdata.FrdInterpolant` (cubic in ``log f`` of
    ``log|H|`` and the unwrapped phase; NaN outside the data). For ``fs``,
    callables and data must already describe the sampled plant.
    """
    if is_lti(plant) and plant.isctime() and fs is not None:
        import control as ct  # python-control imports matplotlib: keep it off the import path

        if plant.ninputs != 1 or plant.noutputs != 1:
            raise StageConfigError(
                f"expected a SISO plant, received {plant.noutputs} outputs x {plant.ninputs} inputs", key="plant"
            )
        sys = ct.ss(plant)
        Ad, Bd = zoh(sys.A, sys.B, 1.0 / fs)
        plant = ct.ss(Ad, Bd, sys.C, sys.D, 1.0 / fs)
    elif is_lti(plant) and plant.isdtime() and (fs is None or not math.isclose(plant.dt, 1.0 / fs, rel_tol=1e-9)):
        raise StageConfigError(f"discrete plant has dt = {plant.dt!r}; expected dt = 1/fs with fs = {fs!r}",
                               key="plant")
    return read_response(plant, fs, name="plant", min_points=min_points)


def _check_stable(plant) -> None:
    if not is_lti(plant):
        return
    p = np.asarray(plant.poles(), dtype=complex)
    if plant.isctime():
        bad = p[p.real > 1e-8 * np.maximum(1.0, np.abs(p))]
    else:
        bad = p[np.abs(p) > 1.0 + 1e-10]
    if bad.size:
        raise ModelError(
            f"plant is unstable: poles {np.round(bad, 6).tolist()} lie in the right half plane "
            "(or outside the unit circle); tune() expects a stable or marginally stable plant "
            "(integrators allowed) - stabilise it first"
        )


def tune(
    plant,
    fc: float,
    phase_margin: float,
    notches=(),
    *,
    integral_ratio: float = 10.0,
    fs: float | None = None,
    delay: bool = False,
    f_range: tuple[float, float] = (0.1, 5000.0),
) -> TuningResult:
    """Place PID gains for a target crossover and phase margin.

    Parameters
    ----------
    plant : callable, (f_hz, H) data, control.LTI or control.FRD
        SISO plant: ``plant(f_hz) -> complex``, frequency-response data
        ``(f_hz, H)`` (e.g. a measured decoupled channel), a python-control
        ``FrequencyResponseData`` or a python-control state-space/transfer
        function (continuous ones are discretised with ZOH when ``fs`` is
        given; callables and data must then be the sampled plant).
    fc : float
        Target open-loop crossover frequency [Hz].
    phase_margin : float
        Target phase margin [deg], in (0, 90).
    notches : sequence of Notch
        Notch filters kept in the loop (their phase lag is compensated).
    integral_ratio : float
        ``fc / f_i``, how far below crossover the integrator corner sits [-], > 1.
    fs : float, optional
        Sampling frequency [Hz] for a discrete design.
    delay : bool
        With ``fs``: include a one-sample computation delay.
    f_range : (float, float)
        Frequency range [Hz] for the reported margins (clipped to the data
        for FRD plants).

    Returns
    -------
    TuningResult

    Raises
    ------
    ModelError
        Unstable plant; required phase lead not achievable with positive
        gains (< 0 or >= 90 deg); tuned loop closed-loop unstable.
    StageConfigError
        Bad numbers; a notch at or above Nyquist; ``fc`` outside FRD data.

    Notes
    -----
    Stability checks. A python-control state-space/transfer-function plant is
    refused when it has poles in the right half plane (outside the unit
    circle), and the tuned loop's closed-loop poles are checked. A callable or
    FRD plant has no poles to inspect: it is *assumed* stable (P = 0 open-loop
    unstable poles) and the tuned loop is checked with the Nyquist count
    :func:`stagelab.control.margins.nyquist_count` on the frequency grid
    (``Z = P + N``): ``N > 0`` (clockwise encirclements of -1) means the closed
    loop is unstable, ``N < 0`` (counter-clockwise) proves the plant has at
    least ``-N`` unstable poles - both raise ``ModelError``. An unstable plant
    whose tuned loop does not encircle -1 (``N = 0``, closed loop unstable
    with ``Z = P``) cannot be told from a stable one by frequency-response
    data; give such a plant as a python-control system.
    """
    fc = float(fc)
    pm = float(phase_margin)
    if not (math.isfinite(fc) and fc > 0):
        raise StageConfigError(f"expected a positive crossover frequency [Hz], received {fc!r}", key="fc")
    if not (0.0 < pm < 90.0):
        raise StageConfigError(f"expected a phase margin in (0, 90) deg, received {pm!r}", key="phase_margin")
    if not (integral_ratio > 1.0):
        raise StageConfigError(f"expected integral_ratio > 1, received {integral_ratio!r}", key="integral_ratio")
    notches = tuple(notches)
    if fs is not None:
        fs = float(fs)
        if not fc < 0.5 * fs:
            raise StageConfigError(f"crossover {fc:g} Hz must lie below Nyquist {0.5 * fs:g} Hz", key="fc")
    _check_stable(plant)
    P = plant_response(plant, fs)
    if P.kind == "data":
        f_lo, f_hi = P.band
        if not f_lo <= fc <= f_hi:
            raise StageConfigError(
                f"crossover {fc:g} Hz lies outside the plant data ({f_lo:g} .. {f_hi:g} Hz)", key="fc"
            )
        f_range = (max(f_range[0], f_lo), min(f_range[1], f_hi))
    template = Controller(PID(1.0, 0.0, 0.0, 0.0), notches)
    if fs is not None:
        template.discretize(fs)  # raises for a notch above Nyquist
        Nd = Controller(PID(1.0, 0.0, 0.0, 0.0), notches).discretize(fs, delay=delay)
        Nc = complex(freqresp_discrete(Nd.sos, [fc], fs)[0])
    else:
        Nc = complex(template.notch_response([fc])[0])
    Pc = complex(np.asarray(P(np.array([fc])))[0])
    if not np.isfinite(Pc) or Pc == 0:
        raise ModelError(f"plant response at fc = {fc:g} Hz is {Pc!r}; expected finite and non-zero")

    pid, alpha = _place_gains(fc, pm, Pc, Nc, notches, integral_ratio, fs, delay)
    controller = Controller(pid, notches)
    disc = None if fs is None else controller.discretize(fs, delay=delay)
    sos = controller.sos() if disc is None else disc.sos
    C = controller.frequency_response if disc is None else disc.frequency_response
    L = P.series(C, **dict(zip(("features_hz", "dampings"), sos_features(sos, fs))))
    margins = loop_margins(L, f_min=f_range[0], f_max=f_range[1], fs=fs)
    if is_lti(plant):
        _check_closed_loop(plant, controller, disc)
    else:
        _check_nyquist(L, f_range, fs)
    return TuningResult(controller, disc, margins, fc, pm, alpha)


def _place_gains(fc, pm, Pc, Nc, notches, integral_ratio, fs, delay) -> tuple[PID, float]:
    """Series-form PID for ``|L(fc)| = 1`` and the phase margin ``pm`` (fixed-point corrected when discrete).

    ``Pc``, ``Nc``: plant and notch-chain responses at ``fc``. Returns the PID
    and the lead ratio ``alpha``.
    """
    wc = 2.0 * math.pi * fc
    wi = wc / integral_ratio
    lag_i = math.degrees(math.atan(1.0 / integral_ratio))
    loop_phase = math.degrees(np.angle(Pc * Nc))
    shown_phase = loop_phase - 360.0 if loop_phase > 0 else loop_phase  # as read off a Bode plot, (-360, 0]
    # phase the PID must supply at fc
    need = (-180.0 + pm - loop_phase + 180.0) % 360.0 - 180.0
    k_scale = 1.0
    pid = None
    alpha = math.nan
    converged = fs is None
    for _ in range(30):
        lead = need + lag_i
        if not (0.0 < lead < 89.0):
            raise ModelError(
                f"reaching PM = {pm:g} deg at fc = {fc:g} Hz needs {lead:.1f} deg of derivative phase lead "
                f"(plant+notch phase there is {shown_phase:.1f} deg); a filtered PID with positive gains gives "
                "0..89 deg - lower the phase margin, move the crossover or change the notches"
            )
        alpha = math.tan(math.radians(0.5 * (lead + 90.0)))
        wz, wp = wc / alpha, wc * alpha
        # |C(j wc)| of the series form
        s = 1j * wc
        c_unit = (1 + wi / s) * (1 + s / wz) / (1 + s / wp)
        k = k_scale / abs(c_unit * Pc * Nc)
        pid = series_to_parallel(k, wi, wz, wp)
        if fs is None:
            break
        d = Controller(pid, notches).discretize(fs, delay=delay)
        Lc = complex(d.frequency_response([fc])[0] * Pc)
        err_phase = (-180.0 + pm) - math.degrees(np.angle(Lc))
        err_phase = (err_phase + 180.0) % 360.0 - 180.0
        if abs(err_phase) < 1e-7 and abs(abs(Lc) - 1.0) < 1e-10:
            converged = True
            break
        need += err_phase
        k_scale /= abs(Lc)
    if not converged and not (abs(err_phase) < 0.05 and abs(abs(Lc) - 1.0) < 1e-3):
        raise ModelError(
            f"the discrete design did not converge at fc = {fc:g} Hz (phase error {err_phase:.3g} deg, "
            f"|L(fc)| = {abs(Lc):.4g}); fc is too close to Nyquist or the sampled plant varies too fast there"
        )
    return pid, alpha


def _check_nyquist(L, f_range, fs) -> None:
    """Closed-loop check of a loop with a callable/FRD plant (assumed stable), by the Nyquist count."""
    nc = nyquist_count(L, f_min=f_range[0], f_max=f_range[1], fs=fs)
    if nc.encirclements is None:
        warnings.warn(f"tune(): closed-loop stability of the tuned loop not checked: {nc.reason}", stacklevel=3)
    elif nc.encirclements < 0:
        raise ModelError(
            f"the tuned loop encircles -1 counter-clockwise {-nc.encirclements} time(s), so the plant has at least "
            f"{-nc.encirclements} unstable pole(s); tune() expects a stable or marginally stable plant "
            "(integrators allowed) - stabilise it first"
        )
    elif nc.encirclements > 0:
        raise ModelError(
            f"the tuned loop is closed-loop unstable (Nyquist: {nc.encirclements} clockwise encirclement(s) of -1 "
            "with the plant assumed stable); the crossover or phase margin cannot be met with this structure - "
            "add notches for the structural modes or lower fc"
        )


def _check_closed_loop(plant, controller, disc) -> None:
    import control as ct  # python-control imports matplotlib: keep it off the import path

    if disc is None:
        C = to_control(controller)
        G = ct.ss(plant)
        unstable = lambda p: p.real > 1e-9 * np.maximum(1, abs(p))  # noqa: E731
    else:
        C = to_control(disc)
        G = ct.ss(plant)
        if G.isctime():
            Ad, Bd = zoh(G.A, G.B, disc.dt)
            G = ct.ss(Ad, Bd, G.C, G.D, disc.dt)
        unstable = lambda p: abs(p) > 1 - 1e-12  # noqa: E731
    cl = ct.feedback(ct.series(C, G), 1)
    p = np.asarray(cl.poles())
    bad = p[[bool(unstable(x)) for x in p]]
    if bad.size:
        raise ModelError(
            f"the tuned loop is closed-loop unstable (poles {np.round(bad, 4).tolist()}); "
            "the crossover or phase margin cannot be met with this structure - add notches for the "
            "structural modes or lower fc"
        )


def place_notches(
    freq,
    response,
    *,
    nominal=None,
    f_min: float = 150.0,
    threshold_db: float = 3.0,
    extra_attenuation_db: float = 6.0,
    max_notches: int = 14,
    min_depth: float = 1e-3,
    max_width: float = 0.8,
) -> tuple[Notch, ...]:
    """Automatic notch placement from a frequency response with structural modes.

    Each resonance peak of ``|response / nominal|`` above ``f_min`` higher than
    ``threshold_db`` gets one notch of Eq. (32):

    * ``f0``: the peak frequency (parabolic refinement in ``log f``);
    * ``D``: brings the peak to ``extra_attenuation_db`` below the nominal,
      ``D = 10^(-(h + extra)/20)``, clipped to ``[min_depth, 1)``;
    * ``xi``: the mode's damping ``zeta = df_3dB / (2 f0)`` (half-power width
      of the peak) is cancelled by the notch numerator, ``D xi = zeta``,
      so ``xi = zeta / D`` clipped to ``[zeta, max_width]``.

    Parameters
    ----------
    freq : array_like
        Ascending frequencies [Hz].
    response : array_like of complex
        Measured/modelled plant response at ``freq``.
    nominal : callable or array_like, optional
        Rigid-body (mode-free) response; if omitted, a running median of
        ``log|response|`` over +-0.25 decade is the baseline.
    f_min : float
        Modes below this frequency [Hz] are left alone (they belong to the
        rigid-body/flexure model the PID handles).
    threshold_db, extra_attenuation_db : float
        Peak height that triggers a notch and the target below nominal [dB].
    max_notches : int
        Keep at most this many, the highest peaks first.
    min_depth, max_width : float
        Bounds for ``D`` and ``xi``.

    Returns
    -------
    tuple of Notch
        Sorted by frequency.
    """
    from scipy import signal  # scipy.signal takes ~1.5 s to import: loaded when used
    f = np.asarray(freq, dtype=float)
    H = np.asarray(response, dtype=complex)
    if f.ndim != 1 or f.shape != H.shape or f.size < 16 or np.any(np.diff(f) <= 0):
        raise StageConfigError(
            f"expected ascending 1-D frequencies and a response of the same shape (>= 16 points), "
            f"received shapes {f.shape} and {H.shape}",
            key="freq",
        )
    mag_db = 20 * np.log10(np.abs(H))
    if nominal is None:
        logf = np.log10(f)
        base = np.empty_like(mag_db)
        for i in range(f.size):
            sel = np.abs(logf - logf[i]) <= 0.25
            base[i] = np.median(mag_db[sel])
    else:
        nom = nominal(f) if callable(nominal) else np.asarray(nominal)
        base = 20 * np.log10(np.abs(nom))
    excess = mag_db - base
    excess[f < f_min] = -np.inf
    finite = np.where(np.isfinite(excess), excess, -1e3)
    peaks, props = signal.find_peaks(finite, height=threshold_db, prominence=threshold_db)
    order = np.argsort(props["peak_heights"])[::-1][: int(max_notches)]
    out = []
    logf = np.log(f)
    for j in order:
        i = peaks[j]
        h = finite[i]
        x0 = logf[i]
        if 0 < i < f.size - 1:
            y0, y1, y2 = finite[i - 1], finite[i], finite[i + 1]
            den = y0 - 2 * y1 + y2
            if den < 0:
                dx = 0.5 * (y0 - y2) / den
                x0 = logf[i] + dx * (logf[i + 1] - logf[i - 1]) / 2
                h = y1 - 0.25 * (y0 - y2) * dx
        f0 = math.exp(x0)
        # half-power (-3 dB) width of the peak
        lvl = h - 3.0
        lo = i
        while lo > 0 and finite[lo] > lvl:
            lo -= 1
        hi = i
        while hi < f.size - 1 and finite[hi] > lvl:
            hi += 1
        flo = np.interp(lvl, [finite[lo], finite[lo + 1]], [f[lo], f[lo + 1]]) if lo < i else f[lo]
        fhi = np.interp(lvl, [finite[hi], finite[hi - 1]], [f[hi], f[hi - 1]]) if hi > i else f[hi]
        zeta = max((fhi - flo) / (2 * f0), 1e-4)
        depth = min(max(10 ** (-(h + extra_attenuation_db) / 20), min_depth), 0.999)
        width = min(max(zeta / depth, zeta), max_width)
        out.append(Notch(f0=f0, depth=depth, width=width))
    return tuple(sorted(out, key=lambda n: n.f0))


# ------------------------------------------------------------ worst case over plants
@dataclass(frozen=True, eq=False)
class WorstCaseTuning(_Tuned):
    """Outcome of :func:`tune_worst_case`: one controller for a set of plants.

    Attributes
    ----------
    controller : Controller
        PID (Eq. (31)) and notches (the given ones, or shallower where a depth exponent is below 1).
    margins : tuple of LoopMargins
        :func:`~stagelab.control.margins.loop_margins` of the loop on each plant, in the order given.
    fc_target, phase_margin_target : float
        The request [Hz], [deg].
    met : bool
        Every loop crosses over at or above ``fc_target`` with at least ``phase_margin_target``.
    alpha : float
        Lead ratio ``wp/wm = wm/wz`` of the series form [-].
    center_hz : float
        Centre ``wm / 2 pi`` of the lead [Hz].
    depth_exponents : tuple of float
        Per notch, in the order given: the depth used is ``D_i ** beta_i`` [-] (1: as given;
        frequencies and widths are never changed).
    """

    controller: Controller
    margins: tuple
    fc_target: float
    phase_margin_target: float
    met: bool
    alpha: float
    center_hz: float
    depth_exponents: tuple

    @property
    def worst_phase_margin_deg(self) -> float:
        """Smallest phase margin over the plants [deg]."""
        return float(min(m.phase_margin_deg for m in self.margins))

    @property
    def crossover_range_hz(self) -> tuple[float, float]:
        """Lowest and highest gain crossover over the plants (all crossovers of each loop) [Hz]."""
        fcs = [f for m in self.margins for f in (m.crossovers_hz or (m.crossover_hz,))]
        return float(min(fcs)), float(max(fcs))


class _LoopSet:
    """Plants and notch chain on one grid: fast worst-case margins of a series-form PID (search only)."""

    def __init__(self, plants, fc, notches, fs, delay, f_range):
        self.fc, self.fs = fc, fs
        f_hi = f_range[1] if fs is None else min(f_range[1], 0.4999 * fs)
        self.f = np.geomspace(max(f_range[0], fc / 50.0), f_hi, 3000)
        self.P = np.array([np.asarray(P(self.f), dtype=complex) for P in plants])
        self.Pc = np.array([complex(np.asarray(P(np.array([fc])))[0]) for P in plants])
        self.notches, self.delay = tuple(notches), delay
        self.set_depths((1.0,) * len(self.notches))

    def set_depths(self, betas) -> None:
        """Notch chain with the depths ``D_i ** beta_i``."""
        self.betas = tuple(float(b) for b in betas)
        chain = Controller(PID(1.0, 0.0, 0.0, 0.0), _shallower(self.notches, self.betas))
        if self.fs is None:
            self.N, self.Nc = chain.notch_response(self.f), complex(chain.notch_response([self.fc])[0])
        else:
            d = chain.discretize(self.fs, delay=self.delay)
            self.N, self.Nc = d.frequency_response(self.f), complex(d.frequency_response([self.fc])[0])

    def _s(self, f):
        w = 2.0 * math.pi * np.asarray(f, dtype=float)
        if self.fs is None:
            return 1j * w
        return 1j * 2.0 * self.fs * np.tan(w / (2.0 * self.fs))  # plain Tustin: C_d(e^jwT) = C(j 2/T tan(wT/2))

    def series(self, alpha, center_hz, wi):
        """(k, wi, wz, wp) with the weakest loop crossing over at fc."""
        wm = 2.0 * math.pi * center_hz
        wz, wp = wm / alpha, wm * alpha
        s = self._s([self.fc])[0]
        unit = (1 + wi / s) * (1 + s / wz) / (1 + s / wp)
        k = 1.0 / float(np.min(np.abs(unit * self.Nc * self.Pc)))
        return k, wi, wz, wp

    def worst(self, k, wi, wz, wp) -> tuple[float, float]:
        """(smallest phase margin [deg], lowest crossover [Hz]) over the plants, from the grid."""
        s = self._s(self.f)
        L = k * (1 + wi / s) * (1 + s / wz) / (1 + s / wp) * self.N * self.P
        mag = np.log(np.abs(L))
        pm, fmin = math.inf, math.inf
        for row, m in zip(L, mag):
            idx = np.nonzero((m[:-1] >= 0) != (m[1:] >= 0))[0]
            if idx.size == 0:
                return -math.inf, 0.0
            t = m[idx] / (m[idx] - m[idx + 1])
            ph = np.unwrap(np.angle(row))
            phase = np.degrees(ph[idx] + t * (ph[idx + 1] - ph[idx]))
            pm = min(pm, float(np.min((phase + 180.0 + 180.0) % 360.0 - 180.0)))
            fmin = min(fmin, float(np.min(np.exp(np.log(self.f[idx]) + t * np.log(self.f[idx + 1] / self.f[idx])))))
        return pm, fmin


#: Phase margin kept in hand by the search above the target [deg] (the grid's margins are checked by loop_margins).
_PM_IN_HAND = 0.2


#: Smallest depth exponent of ``--notches tune``: each notch keeps at least half of its attenuation in dB.
_MIN_DEPTH_EXPONENT = 0.5
#: Notches costing less than this share of the largest notch's phase lag at fc keep their depth.
_LAG_SHARE = 0.05
#: Bisection steps of the depth search.
_DEPTH_STEPS = 6


def _shallower(notches, betas) -> tuple[Notch, ...]:
    """Notches with the depths ``D_i ** beta_i`` (beta < 1: less attenuation in dB, less phase lag below them)."""
    return tuple(n if b == 1.0 else Notch(n.f0, n.depth ** b, n.width) for n, b in zip(notches, betas))


def _depth_path(notches, fc: float):
    """Depth exponents along one path: ``beta_i(t) = max(0.5, 1 - t w_i)`` for ``t`` in ``[0, t_max]``.

    ``w_i`` is notch ``i``'s phase lag at ``fc`` relative to the largest one's (0 for a notch
    giving lead or costing less than 5 % of the largest lag), so the notches that cost phase at
    the crossover give up depth first and in proportion; at ``t_max`` every such notch is at the
    bound. Returns ``(betas(t), t_max)``; ``t_max`` is 0 when no notch costs phase.
    """
    lag = np.array([max(0.0, -float(np.angle(n.frequency_response(np.array([fc]))[0]))) for n in notches])
    top = float(lag.max()) if lag.size else 0.0
    if top <= 0.0:
        return (lambda t: (1.0,) * len(notches)), 0.0
    w = [float(x / top) if x >= _LAG_SHARE * top else 0.0 for x in lag]
    t_max = (1.0 - _MIN_DEPTH_EXPONENT) / min(x for x in w if x > 0)
    return (lambda t: tuple(max(_MIN_DEPTH_EXPONENT, 1.0 - t * wi) if wi > 0 else 1.0 for wi in w)), t_max


def _tune_depths(ls: _LoopSet, pm: float, wi: float, fc: float) -> tuple:
    """``(betas, alpha, centre)``: the deepest notches along :func:`_depth_path` whose worst case meets ``pm``,
    or, where none does, the best worst case found (bisection in ``t`` after both ends)."""
    path, t_max = _depth_path(ls.notches, fc)
    tried = []

    def attempt(t):
        ls.set_depths(path(t))
        _, (alpha, center), worst = _search(ls, pm, wi)
        tried.append((path(t), alpha, center, worst))
        return worst >= pm

    if attempt(0.0) or t_max == 0.0 or not attempt(t_max):
        best = tried[0] if tried[0][3] >= pm else max(tried, key=lambda r: r[3])
        return best[:3]
    lo, hi, best = 0.0, t_max, tried[-1]
    for _ in range(_DEPTH_STEPS):
        mid = 0.5 * (lo + hi)
        if attempt(mid):
            hi, best = mid, tried[-1]
        else:
            lo = mid
    return best[:3]


def _search(ls: _LoopSet, pm_target: float, wi: float) -> tuple[float, tuple, float]:
    """Lead ratio and centre: the least high-frequency gain ``k alpha^2`` meeting the phase margin,
    or, where none does, the largest worst-case phase margin. Returns (score, (alpha, centre), worst pm)."""
    from scipy import optimize  # scipy.optimize takes ~0.5 s to import: loaded when used
    wi_ok = lambda a, c: 2 * math.pi * c / a > 1.05 * wi  # noqa: E731  (wi < wz keeps the gains positive)

    def score(x):
        a, c = math.exp(x[0]), ls.fc * math.exp(x[1])
        if not (1.02 < a < 40.0 and 0.5 * ls.fc < c < 4.0 * ls.fc and wi_ok(a, c)):
            return 1e6, -math.inf
        k, _, wz, wp = ls.series(a, c, wi)
        pm, fmin = ls.worst(k, wi, wz, wp)
        short = max(0.0, pm_target + _PM_IN_HAND - pm) + max(0.0, ls.fc * (1 - 1e-6) - fmin)
        return 100.0 * short + math.log(k * a * a), pm

    grid = [(math.log(a), math.log(c)) for a in np.geomspace(1.2, 30.0, 14) for c in np.geomspace(0.6, 3.0, 12)]
    scored = sorted((score(x)[0], x) for x in grid)
    best = min((optimize.minimize(lambda x: score(x)[0], np.array(x0), method="Nelder-Mead",
                                  options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 300}) for _, x0 in scored[:2]),
               key=lambda r: r.fun)
    x = best.x if best.fun <= scored[0][0] else np.array(scored[0][1])
    s, pm = score(x)
    return s, (math.exp(x[0]), ls.fc * math.exp(x[1])), pm


def tune_worst_case(
    plants,
    fc: float,
    phase_margin: float,
    notches=(),
    *,
    tune_notches: bool = False,
    integral_ratio: float = 10.0,
    fs: float | None = None,
    delay: bool = False,
    f_range: tuple[float, float] = (0.1, 5000.0),
) -> WorstCaseTuning:
    """One PID for several plants: the worst case meets the phase margin with every crossover at or above ``fc``.

    The PID is the series form of :func:`tune` with its lead centred at a
    free frequency ``f_m``: ``k (1 + wi/s)(1 + s/wz)/(1 + s/wp)``, ``wz = wm/alpha``,
    ``wp = wm alpha``, ``wi = 2 pi fc / integral_ratio``. ``k`` makes the
    weakest loop cross over at ``fc`` (so every loop crosses at or above it);
    ``alpha`` and ``f_m`` are searched (grid, then Nelder-Mead) for the least
    high-frequency gain ``k alpha^2`` whose worst-case phase margin over all
    plants and crossovers is at least ``phase_margin`` (+0.2 deg kept in hand);
    where none is, for the largest worst-case phase margin. The margins
    reported are :func:`~stagelab.control.margins.loop_margins` of the final loops.

    Parameters
    ----------
    plants : sequence of callable, (f_hz, H) data or control.LTI
        SISO plants (read by :func:`plant_response`; sampled plants when ``fs`` is given).
    fc : float
        Lowest allowed crossover [Hz].
    phase_margin : float
        Required worst-case phase margin [deg], in (0, 90).
    notches : sequence of Notch
        Notches in the loop.
    tune_notches : bool
        Also tune each notch's depth, keeping its frequency and width: depths
        ``D_i ** beta_i`` with ``beta_i`` in [0.5, 1] (at least half of each
        notch's attenuation in dB kept), the notches that cost phase at ``fc``
        made shallower first and in proportion to their lag; the deepest
        notches that meet the target are kept.
    integral_ratio : float
        ``fc / f_i`` [-], > 1.
    fs, delay : optional
        Discrete loops at ``fs`` [Hz] (Tustin controller, optional one-sample delay).
    f_range : (float, float)
        Frequency range of the margins [Hz].

    Returns
    -------
    WorstCaseTuning
        ``met`` says whether the target was reached; if not, the controller
        is the best worst case found (never silently less than asked for).
    """
    fc, pm = float(fc), float(phase_margin)
    if not (math.isfinite(fc) and fc > 0):
        raise StageConfigError(f"expected a positive crossover frequency [Hz], received {fc!r}", key="fc")
    if not (0.0 < pm < 90.0):
        raise StageConfigError(f"expected a phase margin in (0, 90) deg, received {pm!r}", key="phase_margin")
    if not integral_ratio > 1.0:
        raise StageConfigError(f"expected integral_ratio > 1, received {integral_ratio!r}", key="integral_ratio")
    if fs is not None and not fc < 0.5 * float(fs):
        raise StageConfigError(f"crossover {fc:g} Hz must lie below Nyquist {0.5 * float(fs):g} Hz", key="fc")
    responses = [plant_response(p, fs) for p in plants]
    if not responses:
        raise StageConfigError("expected at least one plant", key="plants")
    ls = _LoopSet(responses, fc, notches, None if fs is None else float(fs), delay, f_range)
    wi = 2.0 * math.pi * fc / integral_ratio
    if tune_notches:
        betas, alpha, center = _tune_depths(ls, pm, wi, fc)
    else:
        betas, (alpha, center) = (1.0,) * len(ls.notches), _search(ls, pm, wi)[1]
    ls.set_depths(betas)
    k, wi, wz, wp = ls.series(alpha, center, wi)
    controller = Controller(series_to_parallel(k, wi, wz, wp), _shallower(ls.notches, betas))
    C = controller.frequency_response if fs is None else controller.discretize(fs, delay=delay).frequency_response
    margins = tuple(loop_margins(lambda f, P=P: C(f) * P(f), f_min=f_range[0], f_max=f_range[1], fs=fs)
                    for P in responses)
    met = all(m.phase_margin_deg >= pm and min(m.crossovers_hz or (m.crossover_hz,)) >= fc * (1 - 1e-9)
              for m in margins)
    return WorstCaseTuning(controller, margins, fc, pm, met, alpha, center, tuple(betas))
