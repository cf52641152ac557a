"""Dual-stage position control of [Pechgraber2025] Secs. 5.2-5.3 and Table 1.

Control structure (Fig. 7): the measured reduced coordinates ``q_r = [y1, y2,
theta]`` are mapped to modal coordinates ``nu = U^-1 q_r`` (Eq. (27)), each
channel (yaw, pitch, translation) is controlled by the same SISO controller
``C_pos = C_pid * prod C_n,i`` (Eqs. (31)-(33)) -- possible because
``U^T M_r U = I`` aligns the mass lines -- and the modal forces are mapped
back to the actuator forces ``f_r^e = W_r^-1 U^-T f_dec``. ``U`` is
cross-faded between the stiction and sliding regimes with Eq. (28). The
coarse stage (spindle) follows with velocity feed-forward (Eq. (30)) plus a
P controller on the pusher-platform gap.

Table 1's controller, notch table reconstructed
-----------------------------------------------
The notch table prints each 14-value row as 8 + 6 values. Read row by row
(14 frequencies, 14 D_i, 14 xi_i; the order of the rows being f, D, xi):

====  =========  ======  =====
 i    f_n [Hz]   D_i     xi_i
====  =========  ======  =====
 1     245       0.006   0.25
 2     325       0.01    0.13
 3     454       0.1     0.05
 4     550       0.056   0.15
 5     600       0.018   0.2
 6     681       0.032   0.1
 7     713       0.032   0.1
 8     750       0.316   0.08
 9     796       0.1     0.08
10     930       0.1     0.25
11    1089       0.018   0.15
12    1245       0.032   0.15
13    1815       0.178   0.1
14    2375       0.003   0.8
====  =========  ======  =====

PID (Table 1): k_p = 5.6e4, k_I = 1.76e6, k_d = 4.45e2, T_t = 4.97e-4 s, per unit
modal mass (units 1/s^2, 1/s^3, 1/s). Coarse stage: P_cp = 1.35e3. Eq. (30)
gives a spindle speed in rev/s (``omega_ff = (y1' + y2') / (2 p)`` with the
pitch p in m/rev), so P_cp is read in rev/(s m): a gap error of 1 mm
commands 1.35 rev/s = 13.5 mm/s, a loop crossover of P_cp p / (2 pi) = 2.15 Hz
("low bandwidth", Sec. 5.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from stagelab.control import PID, Controller, DiscreteController, Notch, loop_margins, to_control, tune
from stagelab.linear.discretize import zoh
from stagelab.control.export import controller_document
from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError
from stagelab.dualstage.control.modal import MODE_NAMES, BlendCheck, CrossFade, ModalDecoupling, blend_check, modal_decoupling

__all__ = [
    "TABLE1_PID",
    "TABLE1_NOTCHES",
    "TABLE1_P_CP",
    "FS_PAPER",
    "CROSSFADE_T_PAPER",
    "table1_controller",
    "CoarseStageController",
    "DualStageControl",
    "build_control",
    "LoopAnalysis",
    "analyze_loops",
    "mimo_closed_loop_poles",
    "export_document",
    "tune_control",
    "bode_data",
]

#: Sampling rate of the real-time implementation [Hz] (Sec. 6.1).
FS_PAPER = 10_000.0

#: PID of Table 1 ([Pechgraber2025] Eq. (31)), per unit modal mass.
TABLE1_PID = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)

_F = (245, 325, 454, 550, 600, 681, 713, 750, 796, 930, 1089, 1245, 1815, 2375)
_D = (0.006, 0.01, 0.1, 0.056, 0.018, 0.032, 0.032, 0.316, 0.1, 0.1, 0.018, 0.032, 0.178, 0.003)
_XI = (0.25, 0.13, 0.05, 0.15, 0.2, 0.1, 0.1, 0.08, 0.08, 0.25, 0.15, 0.15, 0.1, 0.8)
#: The 14 notches of Table 1 (Eq. (32)), reconstructed from the 8 + 6 print (see module docstring).
TABLE1_NOTCHES = tuple(Notch(f0=float(f), depth=d, width=x) for f, d, x in zip(_F, _D, _XI))

#: Coarse-stage P gain of Table 1 [rev/(s m)] (units: see module docstring).
TABLE1_P_CP = 1.35e3

#: Cross-fade time of Eq. (28) [s]: "set for a duration of T = 1 s" (Sec. 6.3, Fig. 11), started at the
#: start of the acceleration (stiction -> sliding) and of the deceleration phase (sliding -> stiction).
CROSSFADE_T_PAPER = 1.0


def table1_controller() -> Controller:
    """Table 1's position controller ``C_pos`` (Eq. (33)): PID + 14 notches."""
    return Controller(TABLE1_PID, TABLE1_NOTCHES)


@dataclass(frozen=True)
class CoarseStageController:
    """Spindle (coarse stage) command: Eq. (30) feed-forward + P on the gap.

    Parameters
    ----------
    kp : float
        P gain ``P_cp`` [rev/(s m)] on the gap error.
    pitch : float
        Spindle pitch ``p`` [m/rev].
    """

    kp: float = TABLE1_P_CP
    pitch: float = 0.01

    def __post_init__(self) -> None:
        for k in ("kp", "pitch"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v > 0):
                raise StageConfigError(f"expected a positive number, received {getattr(self, k)!r}", key=f"coarse.{k}")
            object.__setattr__(self, k, v)

    def feedforward(self, y1_dot_ref, y2_dot_ref):
        """Spindle speed feed-forward ``(y1' + y2') / (2 p)`` [rev/s], [Pechgraber2025] Eq. (30)."""
        return (np.asarray(y1_dot_ref) + np.asarray(y2_dot_ref)) / (2.0 * self.pitch)  # Eq. (30)

    def command(self, gap_error, y1_dot_ref=0.0, y2_dot_ref=0.0):
        """Spindle speed [rev/s]: feed-forward plus ``kp * gap_error``.

        Parameters
        ----------
        gap_error : float
            Platform position minus pusher position minus the nominal gap [m]
            (positive: the platform runs ahead, the spindle speeds up).
        y1_dot_ref, y2_dot_ref : float
            Reference velocities [m/s].
        """
        return self.feedforward(y1_dot_ref, y2_dot_ref) + self.kp * np.asarray(gap_error)

    def command_rad_s(self, gap_error, y1_dot_ref=0.0, y2_dot_ref=0.0):
        """As :meth:`command`, in [rad/s] (for a motor driver taking angular velocity)."""
        return 2.0 * math.pi * self.command(gap_error, y1_dot_ref, y2_dot_ref)

    @property
    def crossover_hz(self) -> float:
        """Crossover of the gap loop ``L = kp p / s`` [Hz] (the pusher moves ``p`` per rev)."""
        return self.kp * self.pitch / (2.0 * math.pi)

    @classmethod
    def for_crossover(cls, fc_hz: float, pitch: float) -> "CoarseStageController":
        """Gain for a desired gap-loop crossover ``f_c,cp`` [Hz] (Sec. 5.3)."""
        return cls(kp=2.0 * math.pi * float(fc_hz) / float(pitch), pitch=pitch)


@dataclass(frozen=True, eq=False)
class DualStageControl:
    """The complete position controller of Fig. 7 for one stage.

    Attributes
    ----------
    stage : str
        Stage name.
    stiction, sliding : ModalDecoupling
        Decoupling of both regimes.
    controllers : tuple of Controller
        One per channel in :data:`~stagelab.dualstage.control.modal.MODE_NAMES` order.
    crossfade : CrossFade
        Transition schedule (Eq. (28)).
    coarse : CoarseStageController
        Spindle command.
    """

    stage: str
    stiction: ModalDecoupling
    sliding: ModalDecoupling
    controllers: tuple
    crossfade: CrossFade
    coarse: CoarseStageController

    @property
    def channels(self) -> tuple:
        """Channel names (yaw, pitch, translation)."""
        return MODE_NAMES

    def regime(self, name: str) -> ModalDecoupling:
        """Decoupling of ``"stiction"`` or ``"sliding"``."""
        if name not in ("stiction", "sliding"):
            raise StageConfigError(f"expected regime 'stiction' or 'sliding', received {name!r}", key="regime")
        return self.stiction if name == "stiction" else self.sliding

    def discretize(self, fs: float = FS_PAPER, *, delay: bool = False) -> tuple[DiscreteController, ...]:
        """Discrete controllers per channel (Tustin, notches pre-warped)."""
        return tuple(c.discretize(fs, delay=delay) for c in self.controllers)

    def control_systems(self, fs: float | None = None, *, form: str = "ss", delay: bool = False) -> dict:
        """python-control systems of the channel controllers, ``{channel: system}``.

        Parameters
        ----------
        fs : float, optional
            Sampling frequency [Hz]: the discrete controllers (Tustin, notches
            pre-warped, as exported); continuous if omitted.
        form : {"ss", "tf", "sections"}
            ``StateSpace`` (series of per-section realisations, default),
            ``TransferFunction`` (multiplied out; warns when inaccurate, as the
            31st-order discrete Table 1 controller is) or a list of per-section
            ``TransferFunction``.
        delay : bool
            With ``fs``: include the one-sample computation delay.
        """
        dt = None if fs is None else 1.0 / float(fs)
        return {ch: to_control(c, dt, form, delay=delay) for ch, c in zip(self.channels, self.controllers)}

    def transforms(self, w_sliding: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Blended ``(U^-1, W_r^-1 U^-T)`` at sliding weight ``w_sliding`` in [0, 1].

        ``nu = T_meas @ q_r``; ``f_r^e = T_force @ f_dec``.
        """
        w = float(w_sliding)
        if not 0.0 <= w <= 1.0:
            raise StageConfigError(f"expected a weight in [0, 1], received {w!r}", key="w_sliding")
        Tm = CrossFade.blend(self.stiction.U_inv, self.sliding.U_inv, w)
        Tf = CrossFade.blend(self.stiction.force_transform, self.sliding.force_transform, w)
        return Tm, Tf

    def blend_check(self) -> BlendCheck:
        """Smallest singular values over the blend (see :func:`~stagelab.dualstage.control.modal.blend_check`)."""
        return blend_check(self.stiction, self.sliding)


def build_control(
    stage="pechgraber2025",
    controller: Controller | None = None,
    *,
    controllers=None,
    crossfade_T: float = CROSSFADE_T_PAPER,
    coarse_kp: float | None = None,
    cart_mass: bool = False,
) -> DualStageControl:
    """Decouple both regimes of ``stage`` and attach the controllers.

    Parameters
    ----------
    stage : DualStage, str or Path
        Stage (default the bundled ``pechgraber2025``).
    controller : Controller, optional
        Same controller on every channel (Eq. (33)); default Table 1's.
    controllers : sequence of 3 Controller, optional
        One per channel instead.
    crossfade_T : float
        Cross-fade time [s] (default 1 s, Sec. 6.3).
    coarse_kp : float, optional
        Coarse-stage P gain [rev/(s m)]; default Table 1's 1.35e3.
    cart_mass : bool
        Sliding model with the cart masses.
    """
    st = load(stage)
    md_st = modal_decoupling(linear_model(st, "stiction"))
    md_sl = modal_decoupling(linear_model(st, "sliding", cart_mass=cart_mass))
    if controllers is None:
        c = controller if controller is not None else table1_controller()
        controllers = (c, c, c)
    controllers = tuple(controllers)
    if len(controllers) != 3 or not all(isinstance(c, Controller) for c in controllers):
        raise StageConfigError(f"expected 3 Controller objects (yaw, pitch, translation), received {controllers!r}",
                               key="controllers")
    coarse = CoarseStageController(kp=TABLE1_P_CP if coarse_kp is None else coarse_kp, pitch=st.pitch)
    return DualStageControl(st.name, md_st, md_sl, controllers, CrossFade(crossfade_T), coarse)


# ------------------------------------------------------------ loop analysis
def _channel_ss(md: ModalDecoupling, i: int):
    A = np.array([[0.0, 1.0], [-md.omega2[i], -md.D_prime[i, i]]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    return A, B, C


def _ss_resp(A, B, C, z):
    """C (z I - A)^-1 B for SISO, vectorised over z."""
    n = A.shape[0]
    M = z[:, None, None] * np.eye(n) - A
    x = np.linalg.solve(M, np.broadcast_to(B, (z.size, n, 1)))
    return (C @ x)[:, 0, 0]


def _plant_callable(md: ModalDecoupling, i: int, fs: float | None):
    if fs is None:
        return lambda f: md.channel_response(i, f)
    A, B, C = _channel_ss(md, i)
    Ad, Bd = zoh(A, B, 1.0 / fs)
    return lambda f: _ss_resp(Ad, Bd, C, np.exp(2j * np.pi * np.asarray(f, float) / fs))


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


def _siso_closed_loop_poles(Ap, Bp, Cp, ctrl_sys):
    Ac, Bc, Cc, Dc = _ss_of(ctrl_sys)
    # u = -(Cc xc + Dc y),  xc' = Ac xc + Bc (-y)... written as e = -y
    n, m = Ap.shape[0], Ac.shape[0]
    A = np.block([[Ap - Bp @ Dc @ Cp, Bp @ Cc], [-Bc @ Cp, Ac]])
    return np.linalg.eigvals(A) if A.size else np.array([])


def mimo_closed_loop_poles(md: ModalDecoupling, controllers, fs: float | None = None, delay: bool = False):
    """Closed-loop poles of the coupled decoupled plant (full ``D'``) with diagonal control.

    Continuous (``fs=None``) or sampled-data (ZOH plant, discrete controllers).
    Negative feedback ``f_dec = -C(nu)`` with reference 0.
    """
    A, B, C, _ = md.statespace()
    if fs is not None:
        A, B = zoh(A, B, 1.0 / fs)
        systems = [to_control(c.discretize(fs, delay=delay)) for c in controllers]
    else:
        systems = [to_control(c) for c in controllers]
    mats = [_ss_of(s) for s in systems]
    Ac = _blkdiag([m[0] for m in mats])
    Bc = _blkdiag([m[1] for m in mats])
    Cc = _blkdiag([m[2] for m in mats])
    Dc = _blkdiag([m[3] for m in mats])
    Acl = np.block([[A - B @ Dc @ C, B @ Cc], [-Bc @ C, Ac]])
    return np.linalg.eigvals(Acl)


def _blkdiag(blocks):
    return scipy.linalg.block_diag(*blocks)


def _stable(poles, discrete: bool) -> bool:
    p = np.asarray(poles)
    if discrete:
        return bool(np.all(np.abs(p) < 1.0 - 1e-12))
    return bool(np.all(p.real < -1e-9 * np.maximum(1.0, np.abs(p))))


def analyze_loops(
    ctrl: DualStageControl,
    *,
    discrete: bool = False,
    fs: float = FS_PAPER,
    delay: bool = False,
    f_range: tuple[float, float] = (0.1, 5000.0),
    n: int = 20000,
) -> LoopAnalysis:
    """Margins per channel and regime, SISO and MIMO closed-loop stability.

    Each channel loop is ``L_i = C_i G_ii`` with the diagonal decoupled plant
    ``G_ii = 1/(s^2 + D'_ii s + omega_i^2)`` (Eq. (27)); margins from
    frequency-response data (:func:`stagelab.control.loop_margins`). With
    ``discrete=True`` the plant is ZOH-sampled and the controllers are the
    Tustin discretisations at ``fs``. MIMO stability uses the full coupled
    ``D'``.
    """
    fsd = float(fs) if discrete else None
    margins, siso, mimo = {}, {}, {}
    for reg in ("stiction", "sliding"):
        md = ctrl.regime(reg)
        margins[reg], siso[reg] = {}, {}
        for i, ch in enumerate(ctrl.channels):
            c = ctrl.controllers[i]
            P = _plant_callable(md, i, fsd)
            if fsd is None:
                Cf = c.frequency_response
                csys = to_control(c)
                Ap, Bp, Cp = _channel_ss(md, i)
            else:
                dc = c.discretize(fsd, delay=delay)
                Cf = dc.frequency_response
                csys = to_control(dc)
                A, B, Cp = _channel_ss(md, i)
                Ap, Bp = zoh(A, B, 1.0 / fsd)
            margins[reg][ch] = loop_margins(lambda f, Cf=Cf, P=P: Cf(f) * P(f), f_min=f_range[0],
                                            f_max=f_range[1], n=n, fs=fsd)
            siso[reg][ch] = _stable(_siso_closed_loop_poles(Ap, Bp, Cp, csys), fsd is not None)
        mimo[reg] = _stable(mimo_closed_loop_poles(md, ctrl.controllers, fsd, delay), fsd is not None)
    return LoopAnalysis(margins, siso, mimo, discrete, fsd, delay)


def bode_data(ctrl: DualStageControl, f_hz=None, *, discrete: bool = False, fs: float = FS_PAPER,
              delay: bool = False) -> dict:
    """Frequency responses for Bode plots (Fig. 8 style): plant, controller, loop.

    Returns
    -------
    dict
        ``{"f_hz": f, "discrete": bool, "fs_hz": fs or None, regime: {"G": (nf, 3, 3) coupled decoupled plant
        (continuous, Eq. (27)), "C": (3, nf), "L": (3, nf) diagonal loops}}``.
    """
    f = np.geomspace(1.0, 3000.0, 1500) if f_hz is None else np.asarray(f_hz, dtype=float)
    fsd = float(fs) if discrete else None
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
            L[i] = C[i] * _plant_callable(md, i, fsd)(f)
        out[reg] = {"G": G, "C": C, "L": L}
    return out


# ------------------------------------------------------------------ tuning
def tune_control(
    fc: float,
    phase_margin: float,
    *,
    stage="pechgraber2025",
    on: str = "unit-mass",
    notches=TABLE1_NOTCHES,
    fs: float | None = None,
    delay: bool = False,
    integral_ratio: float = 10.0,
) -> tuple[DualStageControl, dict]:
    """Tune the position controllers with :func:`stagelab.control.tune`.

    Parameters
    ----------
    fc, phase_margin : float
        Target crossover [Hz] and phase margin [deg].
    on : {"unit-mass", "stiction", "sliding"}
        ``"unit-mass"``: one controller for all channels, tuned on the mass
        line ``1/s^2`` the normalisation ``U^T M U = I`` gives every channel
        (the paper's approach, Sec. 5.3); ``"stiction"``/``"sliding"``: one
        controller per channel, tuned on that regime's diagonal channel
        ``1/(s^2 + D'_ii s + omega_i^2)``.
    notches : sequence of Notch
        Notches kept in the loop (default Table 1's).
    fs, delay : optional
        Discrete design at ``fs`` [Hz] (ZOH plant, Tustin controller,
        optional one-sample delay).

    Returns
    -------
    (DualStageControl, dict)
        The controller and ``{channel: TuningResult}`` (one key ``"all"`` for unit-mass).
    """
    base = build_control(stage)
    if on == "unit-mass":
        plant = lambda f: 1.0 / (2j * np.pi * np.asarray(f, float)) ** 2  # noqa: E731
        if fs is not None:
            A, B, C = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
            Ad, Bd = zoh(A, B, 1.0 / fs)
            plant = lambda f: _ss_resp(Ad, Bd, C, np.exp(2j * np.pi * np.asarray(f, float) / fs))  # noqa: E731
        r = tune(plant, fc, phase_margin, notches, fs=fs, delay=delay, integral_ratio=integral_ratio)
        results = {"all": r}
        controllers = (r.controller,) * 3
    elif on in ("stiction", "sliding"):
        md = base.regime(on)
        results = {}
        for i, ch in enumerate(base.channels):
            results[ch] = tune(_plant_callable(md, i, fs), fc, phase_margin, notches, fs=fs, delay=delay,
                               integral_ratio=integral_ratio)
        controllers = tuple(results[ch].controller for ch in base.channels)
    else:
        raise StageConfigError(f"expected on = 'unit-mass', 'stiction' or 'sliding', received {on!r}", key="on")
    ctrl = DualStageControl(base.stage, base.stiction, base.sliding, controllers, base.crossfade, base.coarse)
    return ctrl, results


# ------------------------------------------------------------------ export
def export_document(ctrl: DualStageControl, fs: float = FS_PAPER, *, delay: bool = False) -> dict:
    """Everything a real-time target needs, as a :func:`stagelab.control.controller_document`.

    Channels ``yaw``, ``pitch``, ``translation`` (discrete SOS); matrices
    ``U_inv_stiction``, ``U_inv_sliding`` (``nu = U^-1 q_r``) and
    ``force_stiction``, ``force_sliding`` (``f_r^e = W_r^-1 U^-T f_dec``);
    scalars: coarse-stage gain, spindle pitch, cross-fade time; the
    cross-fade schedule in ``meta``.
    """
    disc = ctrl.discretize(fs, delay=delay)
    chk = ctrl.blend_check()
    return controller_document(
        dict(zip(ctrl.channels, disc)),
        fs,
        matrices={
            "U_inv_stiction": ctrl.stiction.U_inv,
            "U_inv_sliding": ctrl.sliding.U_inv,
            "force_stiction": ctrl.stiction.force_transform,
            "force_sliding": ctrl.sliding.force_transform,
        },
        scalars={
            "coarse_kp_rev_per_s_per_m": ctrl.coarse.kp,
            "spindle_pitch_m": ctrl.coarse.pitch,
            "crossfade_T_s": ctrl.crossfade.T,
        },
        meta={
            "stage": ctrl.stage,
            "source": "[Pechgraber2025] Eqs. (27)-(33), Table 1",
            "channels": list(ctrl.channels),
            "coordinates": ["y1 [m]", "y2 [m]", "theta [rad]"],
            "actuators": ["F_a [N]", "F_b [N]", "F_c [N]"],
            "signal_flow": "nu = U_inv(w) q_r; e = nu_ref - nu; f_dec[i] = C_i(e[i]); f = force(w) f_dec; "
                           "X(w) = (1 - w) X_stiction + w X_sliding",
            "crossfade": ctrl.crossfade.schedule(),
            "coarse_stage": "omega [rev/s] = (y1_ref' + y2_ref') / (2 p) + kp * gap_error [m] (Eq. (30))",
            "delay_samples": int(delay),
            "blend_min_singular_value": {"measurement": chk.min_sv_measurement, "force": chk.min_sv_force},
            "provenance": {"controller": "Table 1 (notch rows reconstructed from the 8 + 6 print)",
                           "crossfade_T_s": "paper (Sec. 6.3: T = 1 s)"},
        },
        crossfade_T=ctrl.crossfade.T,
    )
